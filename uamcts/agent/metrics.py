"""Table I's metrics over finished episodes, each defined once here (and in the README).

- success rate: successful episodes / episodes, with a 95% Wilson score interval;
- planning efficiency: simulations spent per *successful* episode (the sum of the simulations of
  all its decisions under the planner's stopping rule), averaged over the successful episodes;
- feasibility violations: executed primitives with a collision, drop, precondition or
  unreachable violation / executed primitives (pooled over the episodes);
- also the mean wall time and the mean number of executed primitives per episode, and the
  simulations per episode over *every* episode, successful or not: the search's cost where a
  method never succeeds and planning efficiency has nothing to average.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The 95% Wilson score interval of a binomial proportion (0, 1 for n = 0)."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # exact at the edges (rounding would otherwise leave 10/10 with an upper bound below 1)
    lo = 0.0 if successes <= 0 else max(0.0, min(p, centre - half))
    hi = 1.0 if successes >= n else min(1.0, max(p, centre + half))
    return lo, hi


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Metrics of a group of result rows (dicts as in results.jsonl)."""
    n = len(rows)
    wins = [r for r in rows if r["success"]]
    steps = sum(int(r["steps"]) for r in rows)
    fv = sum(int(r["feasibility_violations"]) for r in rows)
    lo, hi = wilson_interval(len(wins), n)
    return {
        "episodes": n,
        "successes": len(wins),
        "success_rate": len(wins) / n if n else float("nan"),
        "success_ci95": [lo, hi],
        "simulations_per_success": (sum(int(r["simulations"]) for r in wins) / len(wins)
                                    if wins else float("nan")),
        "simulations_per_episode": (sum(int(r["simulations"]) for r in rows) / n
                                    if n else float("nan")),
        "violation_rate": fv / steps if steps else 0.0,
        "violations": fv,
        "primitives": steps,
        "steps_mean": steps / n if n else float("nan"),
        "wall_time_s_mean": sum(float(r["wall_time_s"]) for r in rows) / n if n else float("nan"),
    }


def table(rows: Iterable[dict[str, Any]], tasks: Sequence[str], methods: Sequence[str]) -> dict:
    """``{method: {task or "avg": metrics}}``; "avg" is the mean over tasks of the per-task
    success rates and efficiencies (as the paper averages) and the pooled violation rate and
    simulations per episode."""
    rows = list(rows)
    out: dict[str, dict[str, Any]] = {}
    for m in methods:
        out[m] = {}
        per = []
        for t in tasks:
            group = [r for r in rows if r["method"] == m and r["task"] == t]
            s = summarise(group)
            out[m][t] = s
            per.append(s)
        pooled = summarise([r for r in rows if r["method"] == m and r["task"] in tasks])
        have = [s for s in per if s["episodes"]]
        eff = [s["simulations_per_success"] for s in have if s["successes"]]
        pooled["success_rate"] = (sum(s["success_rate"] for s in have) / len(have)
                                  if have else float("nan"))
        pooled["simulations_per_success"] = sum(eff) / len(eff) if eff else float("nan")
        out[m]["avg"] = pooled
    return out


__all__ = ["summarise", "table", "wilson_interval"]
