"""Check the hand-written language evaluation data and print a summary (outside the test suite).

Three files, written by hand and independently of any grounder (see domain/suites/README.md):

- ``domain/suites/unseen.json``: unseen compositional tasks, each a goal in the literal form of
  :func:`uamcts.domain.goals.parse_goal` (plus ``"tidy": true`` for the tidy clause), a canonical
  instruction, at least three rewordings and an optional scenario;
- ``domain/suites/table1_rewordings.json``: three more rewordings of each of T1-T5;
- ``domain/suites/refused_instructions.json``: instructions a grounder must refuse.

What is checked:

- every suite goal parses, names two or three objects (:func:`object_goals`), and differs from
  every other suite goal, from T1-T5 and from every single-object task of the training family
  (``family_triples()`` -> ``make_task``);
- every scenario names real objects, receptacles, doors, appliances and stations, and builds;
- the optimal plan (A*, :func:`uamcts.domain.astar.search`) from
  ``sample_initial(task, "galley", default_rng(seed)).facts()`` is 20-40 actions for every seed;
- every task and every T1-T5 entry has at least three distinct rewordings;
- the refused corpus: at least 60 entries, known categories, unique texts; ``too_long`` entries
  carry a ``repeat`` count; ``nonsense`` / ``names_nothing`` texts name no kitchen thing; an
  ``impossible`` / ``contradiction`` entry's ``literals`` (its closest literal reading) are
  refused by ``parse_goal`` (an unknown fact, a contradiction, two places, two things held) or
  ask one object to end both hot and cold (becoming hot clears cold and vice versa).

Run from the repository root, with the project's environment or the system python::

    python3 benchmarks/check_suite.py                 # seeds 0-4
    python3 benchmarks/check_suite.py --seeds 0 --no-plans

Exit status 0 when every check passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHIM = "/tmp/shim"


def _import_project():
    """The project's symbolic modules; the shim path (/tmp/shim) only if uamcts does not import."""
    try:
        import uamcts.domain.goals  # noqa: F401
    except ImportError:
        for name in [m for m in sys.modules if m == "uamcts" or m.startswith("uamcts.")]:
            del sys.modules[name]
        sys.path.insert(0, SHIM)
        import uamcts.domain.goals  # noqa: F401


_import_project()

import numpy as np  # noqa: E402

from uamcts.errors import ConfigError, UamctsError  # noqa: E402
from uamcts.domain.goals import goal_key, goal_task, object_goals, parse_goal  # noqa: E402
from uamcts.domain.initial import sample_initial  # noqa: E402
from uamcts.domain.astar import SearchLimitError, search  # noqa: E402
from uamcts.domain.tasks import TASKS, Scenario, family_triples, make_task  # noqa: E402
from uamcts.domain.vocabulary import (  # noqa: E402
    APPLIANCES,
    OBJECTS,
    OPENABLES,
    RECEPTACLES,
    STATIONS,
)

SUITE = ROOT / "domain" / "suites" / "unseen.json"
TABLE1 = ROOT / "domain" / "suites" / "table1_rewordings.json"
REFUSED = ROOT / "domain" / "suites" / "refused_instructions.json"
EARLIER_T1_T5 = ROOT / "benchmarks" / "reworded_instructions.json"

MIN_TASKS = 22
MIN_REWORDINGS = 3
MIN_REFUSED = 60
PLAN_RANGE = (20, 40)
OBJECT_GOALS = (2, 3)
CATEGORIES = ("nonsense", "names_nothing", "impossible", "contradiction", "too_long")
TASK_KEYS = {"id", "instruction", "goal", "tidy", "rewordings", "scenario"}
SCENARIO_KEYS = {"start", "dirty", "clean", "robot_start", "open", "on", "keep_free"}
#: words that name a kitchen thing (vocabulary names and everyday synonyms): a nonsense or
#: names-nothing text must contain none of them
KITCHEN_WORDS = (
    {o.name for o in OBJECTS if o.slice_of is None}
    | {"loaf", "slice", "refrigerator", "cupboard", "bin", "trash", "garbage", "table", "counter",
       "stove", "hob", "burner", "tap", "faucet", "sink", "drawer", "microwave", "fridge", "cabinet"}
)


class Report:
    def __init__(self) -> None:
        self.errors: list[str] = []

    def fail(self, where: str, msg: str) -> None:
        self.errors.append(f"{where}: {msg}")

    def check(self, ok: bool, where: str, msg: str) -> bool:
        if not ok:
            self.fail(where, msg)
        return ok


def _load(path: Path, rep: Report):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        rep.fail(str(path.relative_to(ROOT)), f"cannot read: {e}")
        return None


def _rewordings_ok(where: str, canonical: str | None, items, rep: Report) -> int:
    if not rep.check(isinstance(items, list) and all(isinstance(t, str) and t.strip() for t in items),
                     where, "rewordings must be a list of non-empty strings"):
        return 0
    rep.check(len(items) >= MIN_REWORDINGS, where, f"{len(items)} rewordings, need {MIN_REWORDINGS}")
    norm = [" ".join(t.lower().split()) for t in items]
    rep.check(len(set(norm)) == len(norm), where, "rewordings repeat themselves")
    if canonical is not None:
        rep.check(" ".join(canonical.lower().split()) not in norm, where,
                  "a rewording repeats the canonical instruction")
    return len(items)


# --------------------------------------------------------------------------------------------
# The suite
# --------------------------------------------------------------------------------------------

_NAMES = {
    "object": {o.name for o in OBJECTS if o.slice_of is None},
    "receptacle": {r.name for r in RECEPTACLES},
    "openable": {r.name for r in OPENABLES},
    "appliance": {a.name for a in APPLIANCES},
    "station": {s.name for s in STATIONS},
}


def build_scenario(d, where: str, rep: Report) -> Scenario | None:
    if not rep.check(isinstance(d, dict), where, "scenario must be an object"):
        return None
    extra = set(d) - SCENARIO_KEYS
    if not rep.check(not extra, where, f"unknown scenario keys {sorted(extra)}"):
        return None
    start = d.get("start", {})
    ok = rep.check(isinstance(start, dict), where, "scenario.start must map objects to receptacle lists")
    pairs = []
    for o, rs in (start.items() if ok else ()):
        ok &= rep.check(o in _NAMES["object"], where, f"start: {o!r} is not an object that exists at the start")
        ok &= rep.check(isinstance(rs, list) and rs and all(r in _NAMES["receptacle"] for r in rs),
                        where, f"start[{o!r}]: {rs!r} must be a non-empty list of receptacles")
        pairs.append((o, tuple(rs) if isinstance(rs, list) else ()))
    kinds = {"dirty": "object", "clean": "object", "robot_start": "station", "open": "openable",
             "on": "appliance", "keep_free": "receptacle"}
    for key, kind in kinds.items():
        vals = d.get(key, [])
        ok &= rep.check(isinstance(vals, list) and all(v in _NAMES[kind] for v in vals), where,
                        f"scenario.{key}: {vals!r} must list {kind} names")
    if not ok:
        return None
    return Scenario(start=tuple(pairs), dirty=tuple(d.get("dirty", ())), clean=tuple(d.get("clean", ())),
                    robot_start=tuple(d.get("robot_start", ())), open=tuple(d.get("open", ())),
                    on=tuple(d.get("on", ())), keep_free=tuple(d.get("keep_free", ())))


def training_goal_keys() -> dict:
    """goal_key -> name for every single-object family task and T1-T5."""
    keys = {}
    for triple in family_triples():
        keys[goal_key(make_task("family", *triple, Scenario()).goal)] = ":".join(triple)
    for t in TASKS:
        keys[goal_key(t.goal)] = t.id
    return keys


def check_suite(data, seeds: list[int], plans: bool, rep: Report) -> list[dict]:
    rows: list[dict] = []
    if data is None:
        return rows
    rep.check(isinstance(data, dict) and data.get("suite") == "unseen", "suite", "top level must be "
              "an object with \"suite\": \"unseen\"")
    tasks = data.get("tasks") if isinstance(data, dict) else None
    if not rep.check(isinstance(tasks, list), "suite", "\"tasks\" must be a list"):
        return rows
    rep.check(len(tasks) >= MIN_TASKS, "suite", f"{len(tasks)} tasks, need at least {MIN_TASKS}")
    trained = training_goal_keys()
    seen_ids: set[str] = set()
    seen_goals: dict = {}
    for i, t in enumerate(tasks):
        where = f"suite[{i}]"
        if not rep.check(isinstance(t, dict), where, "a task must be an object"):
            continue
        tid = t.get("id")
        where = f"suite {tid}"
        rep.check(isinstance(tid, str) and tid not in seen_ids, where, "id missing or repeated")
        seen_ids.add(tid)
        extra = set(t) - TASK_KEYS
        rep.check(not extra, where, f"unknown keys {sorted(extra)}")
        instr = t.get("instruction")
        rep.check(isinstance(instr, str) and instr.strip(), where, "no instruction")
        tidy = t.get("tidy", False)
        rep.check(isinstance(tidy, bool), where, "\"tidy\" must be true or false")
        lits = t.get("goal")
        row = {"id": tid, "tidy": bool(tidy), "lengths": [], "expanded": 0, "time_s": 0.0,
               "rewordings": _rewordings_ok(where, instr if isinstance(instr, str) else None,
                                            t.get("rewordings"), rep)}
        rows.append(row)
        if not rep.check(isinstance(lits, list) and lits and all(isinstance(x, str) for x in lits),
                         where, "goal must be a non-empty list of literals"):
            continue
        rep.check(not any(x.strip().lower() == "tidy" for x in lits), where,
                  "write the tidy clause as \"tidy\": true, not in the goal list")
        try:
            goal = parse_goal(list(lits) + (["tidy"] if tidy else []))
        except ConfigError as e:
            rep.fail(where, f"goal does not parse: {e}")
            continue
        row["literals"] = len(lits)
        n_obj = len(object_goals(goal))
        row["objects"] = n_obj
        rep.check(OBJECT_GOALS[0] <= n_obj <= OBJECT_GOALS[1], where,
                  f"{n_obj} object goals, want {OBJECT_GOALS[0]}-{OBJECT_GOALS[1]}")
        key = goal_key(goal)
        rep.check(key not in trained, where, f"goal equals the training/evaluation task {trained.get(key)}")
        rep.check(key not in seen_goals, where, f"goal equals that of {seen_goals.get(key)}")
        seen_goals[key] = tid
        scenario = None
        if "scenario" in t:
            scenario = build_scenario(t["scenario"], where, rep)
            if scenario is None:
                continue
        try:
            task = goal_task(goal, str(tid), instr or "", scenario)
        except UamctsError as e:
            rep.fail(where, f"task does not build: {e}")
            continue
        for seed in seeds:
            try:
                facts = sample_initial(task, "galley", np.random.default_rng(seed)).facts()
            except (UamctsError, KeyError) as e:
                rep.fail(where, f"seed {seed}: the scenario does not sample: {e}")
                break
            if not plans:
                continue
            t0 = time.perf_counter()
            try:
                res = search(facts, goal)
            except SearchLimitError as e:
                rep.fail(where, f"seed {seed}: A* gave up ({e}): shrink the task")
                row["lengths"].append(None)
                continue
            except UamctsError as e:
                rep.fail(where, f"seed {seed}: no plan: {e}")
                row["lengths"].append(None)
                continue
            finally:
                row["time_s"] += time.perf_counter() - t0
            row["lengths"].append(res.length)
            row["expanded"] = max(row["expanded"], res.expanded)
            lo, hi = PLAN_RANGE
            rep.check(lo <= res.length <= hi, where, f"seed {seed}: optimal plan {res.length} actions, "
                      f"want {lo}-{hi}")
    return rows


# --------------------------------------------------------------------------------------------
# T1-T5 rewordings
# --------------------------------------------------------------------------------------------


def check_table1(data, rep: Report) -> dict[str, int]:
    counts: dict[str, int] = {}
    if data is None:
        return counts
    ids = [t.id for t in TASKS]
    if not rep.check(isinstance(data, dict) and sorted(data) == sorted(ids), "table1",
                     f"keys must be exactly {ids}"):
        return counts
    earlier: dict = {}
    if EARLIER_T1_T5.exists():
        try:
            earlier = json.loads(EARLIER_T1_T5.read_text())
        except ValueError:
            earlier = {}
    for t in TASKS:
        items = data[t.id]
        counts[t.id] = _rewordings_ok(f"table1 {t.id}", t.instruction, items, rep)
        old = earlier.get(t.id)
        olds = {old} if isinstance(old, str) else set(old or ())
        for s in items if isinstance(items, list) else ():
            rep.check(s not in olds, f"table1 {t.id}", f"repeats benchmarks/reworded_instructions.json: {s!r}")
    return counts


# --------------------------------------------------------------------------------------------
# The refused corpus
# --------------------------------------------------------------------------------------------

_WORD = re.compile(r"[a-z]+")


def _domain_conflict(goal) -> str | None:
    """A reason no reachable state meets a goal that parses, or None (only the checks we know)."""
    true = set(goal.true)
    for o in OBJECTS:
        if f"hot({o.name})" in true and f"cold({o.name})" in true:
            return f"the {o.name} both hot and cold (becoming hot clears cold and vice versa)"
    return None


def check_refused(data, rep: Report) -> Counter:
    counts: Counter = Counter()
    if data is None:
        return counts
    if not rep.check(isinstance(data, list), "refused", "top level must be a list"):
        return counts
    rep.check(len(data) >= MIN_REFUSED, "refused", f"{len(data)} entries, need at least {MIN_REFUSED}")
    seen: set[str] = set()
    for i, e in enumerate(data):
        where = f"refused[{i}]"
        if not rep.check(isinstance(e, dict) and isinstance(e.get("text"), str), where, "needs a text"):
            continue
        text, why = e["text"], e.get("why")
        where = f"refused[{i}] {text[:40]!r}"
        if not rep.check(why in CATEGORIES, where, f"why must be one of {CATEGORIES}"):
            continue
        counts[why] += 1
        rep.check(text not in seen, where, "repeated text")
        seen.add(text)
        extra = set(e) - {"text", "why", "literals", "repeat"}
        rep.check(not extra, where, f"unknown keys {sorted(extra)}")
        if why == "too_long":
            n = e.get("repeat")
            rep.check(isinstance(n, int) and n >= 100 and len(text) * n >= 10_000, where,
                      "a too_long entry needs \"repeat\": N with len(text) * N >= 10000")
            continue
        rep.check("repeat" not in e, where, "only too_long entries repeat")
        if why in ("nonsense", "names_nothing"):
            named = sorted(set(_WORD.findall(text.lower())) & KITCHEN_WORDS)
            rep.check(not named, where, f"names kitchen things {named}")
            rep.check("literals" not in e, where, "a text that names nothing has no literal reading")
            continue
        lits = e.get("literals")
        if not rep.check(isinstance(lits, list) and lits and all(isinstance(x, str) for x in lits),
                         where, "an impossible / contradiction entry needs its literal reading "
                         "(\"literals\") to check"):
            continue
        try:
            goal = parse_goal(lits)
        except ConfigError:
            continue  # refused: an unknown fact, a contradiction, two places, two things held
        reason = _domain_conflict(goal)
        rep.check(reason is not None, where, f"its literals {lits} parse to a goal with no known "
                  "conflict: is it really unplannable?")
    return counts


# --------------------------------------------------------------------------------------------


def _seeds(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            a, b = part.split("-", 1)
            out += range(int(a), int(b) + 1)
        elif part:
            out.append(int(part))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", default="0-4", help="seeds of sample_initial (default 0-4)")
    p.add_argument("--no-plans", action="store_true", help="skip the A* plan lengths")
    args = p.parse_args(argv)
    seeds = _seeds(args.seeds)
    rep = Report()

    rows = check_suite(_load(SUITE, rep), seeds, not args.no_plans, rep)
    t1 = check_table1(_load(TABLE1, rep), rep)
    refused = check_refused(_load(REFUSED, rep), rep)

    print(f"unseen suite: {len(rows)} tasks, seeds {seeds}")
    print(f"{'id':<5} {'tidy':<5} {'lits':>4} {'objs':>4} {'rew':>3}  {'plan lengths':<22} "
          f"{'min':>3} {'med':>4} {'max':>3} {'expanded':>8} {'A* s':>6}")
    total_s = 0.0
    all_lengths: list[int] = []
    for r in rows:
        lens = [x for x in r["lengths"] if x is not None]
        all_lengths += lens
        total_s += r["time_s"]
        shown = ",".join("cap" if x is None else str(x) for x in r["lengths"])
        stats = (f"{min(lens):>3} {statistics.median(lens):>4g} {max(lens):>3}" if lens
                 else f"{'-':>3} {'-':>4} {'-':>3}")
        print(f"{str(r['id']):<5} {'yes' if r['tidy'] else 'no':<5} {r.get('literals', 0):>4} "
              f"{r.get('objects', 0):>4} {r['rewordings']:>3}  {shown:<22} {stats} "
              f"{r['expanded']:>8} {r['time_s']:>6.2f}")
    if all_lengths:
        print(f"all: {len(all_lengths)} plans, {min(all_lengths)}-{max(all_lengths)} actions "
              f"(median {statistics.median(all_lengths):g}); A* total {total_s:.1f} s; "
              f"tidy {sum(r['tidy'] for r in rows)}, no tidy {sum(not r['tidy'] for r in rows)}")
    print("T1-T5 rewordings: " + ", ".join(f"{k} {v}" for k, v in t1.items()))
    print(f"refused corpus: {sum(refused.values())} entries: "
          + ", ".join(f"{c} {refused.get(c, 0)}" for c in CATEGORIES))
    if rep.errors:
        print(f"\n{len(rep.errors)} problem(s):")
        for e in rep.errors:
            print("  " + e)
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
