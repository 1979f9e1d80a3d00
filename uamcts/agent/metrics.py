"""Table I's metrics over finished episodes, each defined once here (and in the README).

- success rate: successful episodes / episodes, with a 95% Wilson score interval;
- planning efficiency: simulations spent per *successful* episode (the sum of the simulations of
  all its decisions under the planner's stopping rule), averaged over the successful episodes;
- feasibility violations: executed primitives with a collision, drop, precondition or
  unreachable violation / executed primitives (pooled over the episodes);
- also the mean wall time and the mean number of executed primitives per episode, and the
  simulations per episode over *every* episode, successful or not: the search's cost where a
  method never succeeds and planning efficiency has nothing to average;
- paired success of two methods: over the episodes both ran (the same task, seed and
  instruction), how many only the one solved and how many only the other, with the exact
  two-sided McNemar p-value (the binomial test on those discordant pairs). Both methods meet
  the same initial scene in each pair, so this separates them with fewer episodes than two
  independent success rates would.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

#: the violations that count as feasibility violations (Table I's last number): the primitive
#: failed in the world. A slip is friction's drop: the object moved in the hand. Timeouts and an
#: unstable simulation are the executor's own failures, counted apart in ``violation_kinds``.
FEASIBILITY_KINDS = ("collision", "drop", "precondition", "unreachable", "slip")


def feasibility_violations(row: dict[str, Any]) -> int:
    """A row's feasibility violations, counted from its ``violation_kinds`` by the present
    :data:`FEASIBILITY_KINDS` (so rows written before ``slip`` was counted read as the present
    rows do); the stored count where a row has no kinds."""
    kinds = row.get("violation_kinds")
    if isinstance(kinds, dict):
        return sum(int(n) for k, n in kinds.items() if k in FEASIBILITY_KINDS)
    return int(row.get("feasibility_violations", 0))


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
    fv = sum(feasibility_violations(r) for r in rows)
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


def mcnemar_exact_p(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value: twice the smaller binomial(n, 1/2) tail of the
    discordant pairs, at most 1 (1 when there are none)."""
    n, k = only_a + only_b, min(only_a, only_b)
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def _pair_key(r: dict[str, Any]) -> tuple:
    return (r["task"], int(r["seed"]), r.get("reworded_instruction") or "")


def paired_success(rows: Iterable[dict[str, Any]], method_a: str, method_b: str) -> dict[str, Any]:
    """``method_a`` against ``method_b`` on the episodes both ran: ``pairs``, ``both``,
    ``neither``, ``only_a``, ``only_b`` and ``p`` (:func:`mcnemar_exact_p`)."""
    success: dict[str, dict[tuple, bool]] = {method_a: {}, method_b: {}}
    for r in rows:
        if r["method"] in success:
            success[r["method"]].setdefault(_pair_key(r), bool(r["success"]))
    a, b = success[method_a], success[method_b]
    keys = [k for k in a if k in b]
    only_a = sum(1 for k in keys if a[k] and not b[k])
    only_b = sum(1 for k in keys if b[k] and not a[k])
    both = sum(1 for k in keys if a[k] and b[k])
    return {"pairs": len(keys), "both": both, "neither": len(keys) - both - only_a - only_b,
            "only_a": only_a, "only_b": only_b, "p": mcnemar_exact_p(only_a, only_b)}


# the comparisons the paper's ordering makes: full above each single-model ablation, both
# above the world model alone
ORDERING_PAIRS = (("full", "wm+llm"), ("full", "wm+vlm"), ("wm+llm", "wm"), ("wm+vlm", "wm"))


def ordering_pairs(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """:func:`paired_success` of each pair of :data:`ORDERING_PAIRS` whose methods both ran,
    keyed ``"full vs wm+llm"``."""
    return {f"{a} vs {b}": paired_success(rows, a, b) for a, b in ORDERING_PAIRS
            if a in methods and b in methods}


# -- backend fallbacks --------------------------------------------------------------------------
def episode_fallbacks(row: dict[str, Any]) -> dict[str, dict[str, int]]:
    """The fallbacks of one episode's backends (its ``backend_usage``): backend kind -> reason ->
    count, only for kinds that fell back; fallbacks counted without reasons are "unspecified"."""
    out: dict[str, dict[str, int]] = {}
    for kind, usage in (row.get("backend_usage") or {}).items():
        if not isinstance(usage, dict):
            continue
        reasons = {str(k): int(v) for k, v in (usage.get("fallback_reasons") or {}).items() if v}
        total = int(usage.get("fallbacks") or 0)
        if total > sum(reasons.values()):
            reasons["unspecified"] = total - sum(reasons.values())
        if reasons:
            out[str(kind)] = reasons
    return out


def _fallback_cell(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    from uamcts.agent.rows import BACKEND_ERROR

    reasons: dict[str, dict[str, int]] = {}
    fell_back = 0
    for r in rows:
        used = episode_fallbacks(r)
        fell_back += bool(used)
        for kind, rs in used.items():
            mine = reasons.setdefault(kind, {})
            for reason, n in rs.items():
                mine[reason] = mine.get(reason, 0) + n
    return {"episodes": len(rows), "fell_back": fell_back,
            "fallbacks": sum(n for rs in reasons.values() for n in rs.values()),
            "reasons": {k: dict(sorted(v.items(), key=lambda kv: (-kv[1], kv[0])))
                        for k, v in sorted(reasons.items())},
            "backend_errors": sum(1 for r in rows if r.get("end_reason") == BACKEND_ERROR)}


def fallback_table(rows: Iterable[dict[str, Any]], tasks: Sequence[str],
                   methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per method, over its episodes of ``tasks``: ``episodes``, ``fell_back`` (episodes in
    which a backend answered with its fallback at least once), ``fallbacks`` (how many times),
    ``reasons`` (backend kind -> reason -> count), ``backend_errors`` (episodes ended by a
    backend error), and ``tasks``: the same per task. A cell with ``fell_back`` or
    ``backend_errors`` did not plan on its models alone, and the table says so."""
    rows = list(rows)
    out: dict[str, dict[str, Any]] = {}
    for m in methods:
        mine = [r for r in rows if r["method"] == m and r["task"] in tasks]
        out[m] = {**_fallback_cell(mine),
                  "tasks": {t: _fallback_cell([r for r in mine if r["task"] == t]) for t in tasks}}
    return out


def grounding_table(rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """How often the agent understood the true goal: per method, episodes whose grounded goal
    is the true one, another one, or none (rows from before goals were recorded are left out)."""
    out: dict[str, Any] = {}
    for r in rows:
        if "goal_correct" not in r:
            continue
        m = out.setdefault(r["method"], {"episodes": 0, "correct": 0, "wrong": 0, "none": 0})
        m["episodes"] += 1
        g = r.get("goal_correct")
        m["correct" if g is True else "wrong" if g is False else "none"] += 1
    for m in out.values():
        m["accuracy"] = m["correct"] / m["episodes"] if m["episodes"] else None
    return out


def grounding_line(rows: Sequence[dict[str, Any]]) -> str:
    """One line for a table's header: how many episodes read the true goal, by which grounder."""
    rows = [r for r in rows if "goal_correct" in r]
    if not rows:
        return "not recorded"
    correct = sum(1 for r in rows if r.get("goal_correct") is True)
    none = sum(1 for r in rows if r.get("goal") is None)
    grounders = sorted({str(r.get("grounder")) for r in rows})
    return (f"{correct} of {len(rows)} episodes read the true goal"
            + (f", {none} read none" if none else "") + f" (grounder {', '.join(grounders)})")


__all__ = ["grounding_line", "grounding_table", "ORDERING_PAIRS", "episode_fallbacks", "fallback_table", "mcnemar_exact_p", "ordering_pairs", "paired_success", "summarise",
           "table", "wilson_interval"]
