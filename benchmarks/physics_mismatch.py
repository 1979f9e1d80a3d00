"""Where physics refuses what the rules allow: a skill developer's view of a physics dataset.

A physics world-model dataset (``uamcts collect --source physics``) records, for every attempted
primitive, what physics did. Every row whose action the symbolic domain deems applicable in the
row's facts but which failed in physics is a place where the skills (or the rules) fall short.
This groups them by (action, layout, where the object was or what the hand held) and prints
the groups, most failures first, with the successes of the same group beside them:

    python benchmarks/physics_mismatch.py DATASET_DIR [--top 30] [--json]

An exploration policy retries a failing action, so one stuck configuration can count several
times; ``episodes`` says in how many episodes a group failed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict


def mismatches(directory) -> list[dict]:
    import numpy as np

    from uamcts.models.world_model.dataset import VIOLATION_NAMES, load_dataset
    from uamcts.domain import rules as D
    from uamcts.domain.vocabulary import ACTIONS, FACTS, Verb

    names = np.array([f.key for f in FACTS])
    data, _ = load_dataset(directory)
    layout = {e["id"]: e["layout"] for e in data.episodes}
    groups: dict[tuple, dict] = defaultdict(lambda: {"failures": defaultdict(int), "successes": 0, "episodes": set()})
    for i in range(len(data)):
        _, violation, _ = D.apply(data.facts[i], int(data.actions[i]))
        if violation is not None:  # the rules refuse it too: not a mismatch
            continue
        action = ACTIONS[int(data.actions[i])]
        true = names[data.facts[i]]
        if action.verb is Verb.PICKUP:
            where = [n for n in true if n.startswith((f"on({action.target},", f"in({action.target},"))]
        else:
            where = [n for n in true if n.startswith("holding(")]
        g = groups[(action.name, layout.get(int(data.episode[i]), "?"), ",".join(where) or "-")]
        if data.success[i]:
            g["successes"] += 1
        else:
            g["failures"][VIOLATION_NAMES[int(data.violation[i])]] += 1
            g["episodes"].add(int(data.episode[i]))
    rows = [{"action": a, "layout": lay, "where": w, "failures": dict(g["failures"]),
             "failed": sum(g["failures"].values()), "successes": g["successes"], "episodes": len(g["episodes"])}
            for (a, lay, w), g in groups.items() if g["failures"]]
    return sorted(rows, key=lambda r: (-r["failed"], r["action"], r["layout"]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", help="a physics dataset directory (uamcts collect --source physics)")
    ap.add_argument("--top", type=int, default=30, help="groups printed (default 30)")
    ap.add_argument("--json", action="store_true", help="print every group as JSON")
    args = ap.parse_args(argv)
    from uamcts.errors import UamctsError

    try:
        rows = mismatches(args.data)
    except UamctsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'failed':>6} {'ok':>4} {'eps':>4}  action / layout / where: kinds")
    for r in rows[: args.top]:
        kinds = ", ".join(f"{k} {n}" for k, n in sorted(r["failures"].items()))
        print(f"{r['failed']:>6} {r['successes']:>4} {r['episodes']:>4}  {r['action']} / {r['layout']} / {r['where']}: {kinds}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
