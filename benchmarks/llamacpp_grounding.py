"""The llamacpp goal grounder (SmolLM2-135M through a llama.cpp server on loopback, its answer
constrained by the goal schema) on T1-T5's instructions and the first shipped rewording of each.

    python benchmarks/llamacpp_grounding.py

Prints one line per text (task, correct, seconds, the goal read, its confidence) and a JSON
summary. `uamcts eval-grounders --grounders llamacpp` measures every set, at several seconds a
text on 2 cores.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from uamcts.models.grounders import make_grounder
from uamcts.domain.goals import format_goal, same_goal
from uamcts.domain.tasks import TASKS, get_task

REWORDINGS = Path(__file__).resolve().parents[1] / "domain" / "suites" / "table1_rewordings.json"


def main() -> int:
    texts = [(t.id, t.instruction) for t in TASKS]
    texts += [(tid, rws[0]) for tid, rws in json.loads(REWORDINGS.read_text()).items()]
    rows = []
    with make_grounder("llamacpp", n_threads=2, max_tokens=200) as g:
        for tid, text in texts:
            t0 = time.perf_counter()
            r = g.ground(text)
            dt = time.perf_counter() - t0
            ok = r.understood(g.threshold) and same_goal(r.goal, get_task(tid).goal)
            rows.append({"task": tid, "correct": bool(ok), "seconds": round(dt, 1)})
            print(tid, ok, round(dt, 1), r.goal and format_goal(r.goal), r.confidence, flush=True)
        times = sorted(r["seconds"] for r in rows)
        print(json.dumps({"correct": sum(r["correct"] for r in rows), "n": len(rows),
                          "median_s": times[len(times) // 2], "usage": g.usage()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
