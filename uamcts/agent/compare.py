"""Two eval directories, episode by episode: did a change (of code, machine or configuration)
change any outcome, and what did it do to the time?

Episodes are matched by what names an episode of a sweep, whatever the configuration it ran
under: task, method, seed, world, layout, robot and the reworded instruction (if any). A matched
pair is *the same* when every outcome field is equal (:data:`OUTCOME_FIELDS`: success, why it
ended, steps, simulations, violations and their kinds, simulated time; the simulated time
within a tolerance where one is given). Wall times are not
outcomes; they are summed per method on each side, so a comparison of two machines or two
versions of the executor reads as "the same rows, this much faster".

The same code on another CPU may not give the same simulated time: numpy picks its kernels by
the CPU's instruction set at run time (its AVX-512 ones where the CPU has them), the last bits of
the skills' arithmetic differ, and a loop that waits for the arm to settle ends a few steps
earlier or later (measured: Table I's 200 episodes on an AVX-512 machine, every discrete outcome
the same, the simulated time of 62 episodes off by 4 ms to 4.2 s; with numpy's AVX-512 features
switched off, ``NPY_DISABLE_CPU_FEATURES``, the same machine gave the kept times exactly).
``sim_time_tolerance`` reads such a run as the same; the largest difference of simulated time
is reported either way.

Pure functions over result rows (dicts as in ``results.jsonl``); ``uamcts compare`` is the
command around them.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any, Iterable, Sequence

from uamcts.agent.config import methods_in_order
from uamcts.agent.metrics import feasibility_violations, summarise
from uamcts.agent.report import count_or_dash, rate_or_dash

# what an episode's row says happened; equal on both sides means the episode was the same
OUTCOME_FIELDS = ("success", "end_reason", "steps", "simulations", "feasibility_violations",
                  "violations", "violation_kinds", "sim_time_s")
# where the time went: compared as sums per method, never as outcomes
TIME_FIELDS = ("wall_time_s", "plan_wall_s", "exec_wall_s")
# an episode's identity across configurations
MATCH_FIELDS = ("task", "method", "seed", "world", "layout", "robot", "reworded_instruction")


def match_key(row: dict[str, Any]) -> tuple:
    return tuple((row.get(f) or "") if f == "reworded_instruction" else row.get(f)
                 for f in MATCH_FIELDS)


def episode_label(row: dict[str, Any]) -> str:
    """``T1 full s3`` (with the layout, robot or world where they are not the defaults, and
    ``reworded`` for a reworded instruction)."""
    extra = [v for f, v, default in (("world", row.get("world"), "physics"),
                                     ("layout", row.get("layout"), "galley"),
                                     ("robot", row.get("robot"), "Panda")) if v and v != default]
    if row.get("reworded_instruction"):
        extra.append("reworded")
    return " ".join([str(row["task"]), str(row["method"]), f"s{row['seed']}", *extra])


def _sim_time_gap(a: dict[str, Any], b: dict[str, Any]) -> float | None:
    """|a - b| of the two rows' simulated times, or None where either lacks a number."""
    ta, tb = a.get("sim_time_s"), b.get("sim_time_s")
    if isinstance(ta, bool) or isinstance(tb, bool) or not isinstance(ta, (int, float)) \
            or not isinstance(tb, (int, float)):
        return None
    return abs(float(ta) - float(tb))


def outcome_differences(a: dict[str, Any], b: dict[str, Any],
                        sim_time_tolerance: float = 0.0) -> dict[str, list[Any]]:
    """``{field: [a's value, b's value]}`` for the outcome fields that differ; simulated times
    within ``sim_time_tolerance`` seconds of each other count as equal."""
    out = {}
    for f in OUTCOME_FIELDS:
        if f == "feasibility_violations":  # counted by the present kinds on both sides
            fa, fb = feasibility_violations(a), feasibility_violations(b)
            if fa != fb:
                out[f] = [fa, fb]
            continue
        if a.get(f) == b.get(f):
            continue
        if f == "sim_time_s" and sim_time_tolerance > 0:
            gap = _sim_time_gap(a, b)
            if gap is not None and gap <= sim_time_tolerance:
                continue
        out[f] = [a.get(f), b.get(f)]
    return out


def _by_key(rows: Iterable[dict[str, Any]]) -> dict[tuple, dict[str, Any]]:
    out: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        out.setdefault(match_key(r), r)  # the first of duplicates, as ResultsStore keeps it
    return out


def _side(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    s = summarise(rows)
    times = {f: sum(float(r.get(f) or 0.0) for r in rows) for f in TIME_FIELDS}
    return {"episodes": s["episodes"], "successes": s["successes"],
            "success_rate": s["success_rate"],
            "simulations_per_success": s["simulations_per_success"],
            "violations": s["violations"], "primitives": s["primitives"], **times}


def compare_rows(rows_a: Sequence[dict[str, Any]], rows_b: Sequence[dict[str, Any]],
                 sim_time_tolerance: float = 0.0) -> dict[str, Any]:
    """Match the rows of two sweeps and say what differs (simulated times within
    ``sim_time_tolerance`` seconds counted as equal; 0: exactly).

    Returns ``matched``, ``same`` and ``different`` (counts), ``only_a`` and ``only_b`` (episode
    labels), ``differences`` (one entry per differing pair: its label and
    :func:`outcome_differences`), and ``methods``: per method, the summary of the matched
    episodes on each side (success, simulations per success, violations, summed wall times) and
    ``wall_ratio`` (b's summed wall time over a's, on the matched episodes);
    ``sim_time_tolerance_s`` and ``max_sim_time_gap_s`` (the largest difference of simulated
    time over the matched pairs, None where no pair has both).
    """
    if not sim_time_tolerance >= 0 or sim_time_tolerance == float("inf"):
        raise ValueError(f"sim_time_tolerance must be a finite number of seconds, 0 or more; got {sim_time_tolerance}")
    a, b = _by_key(rows_a), _by_key(rows_b)
    common = [k for k in a if k in b]
    gaps = [g for g in (_sim_time_gap(a[k], b[k]) for k in common) if g is not None]
    diffs = {k: outcome_differences(a[k], b[k], sim_time_tolerance) for k in common}
    differences = [{"episode": episode_label(a[k]), "fields": diffs[k]} for k in common if diffs[k]]
    per_method: dict[str, dict[str, Any]] = {}
    grouped: dict[str, list[tuple]] = defaultdict(list)
    for k in common:
        grouped[a[k]["method"]].append(k)
    for m in methods_in_order(a[k]["method"] for k in common):
        ka = grouped[m]
        side_a, side_b = _side([a[k] for k in ka]), _side([b[k] for k in ka])
        same = sum(1 for k in ka if not diffs[k])
        per_method[m] = {
            "episodes": len(ka), "same": same, "a": side_a, "b": side_b,
            "wall_ratio": (side_b["wall_time_s"] / side_a["wall_time_s"]
                           if side_a["wall_time_s"] > 0 else float("nan")),
        }
    total_a = sum(p["a"]["wall_time_s"] for p in per_method.values())
    total_b = sum(p["b"]["wall_time_s"] for p in per_method.values())
    return {
        "matched": len(common),
        "same": len(common) - len(differences),
        "different": len(differences),
        "only_a": sorted(episode_label(a[k]) for k in a if k not in b),
        "only_b": sorted(episode_label(b[k]) for k in b if k not in a),
        "differences": differences,
        "sim_time_tolerance_s": float(sim_time_tolerance),
        "max_sim_time_gap_s": max(gaps) if gaps else None,
        "methods": per_method,
        "wall_time_s": {"a": total_a, "b": total_b,
                        "ratio": total_b / total_a if total_a > 0 else float("nan")},
        "codes": {"a": sorted({str(r.get("code")) for r in rows_a}),
                  "b": sorted({str(r.get("code")) for r in rows_b})},
    }


def render_comparison(result: dict[str, Any], name_a: str, name_b: str, max_listed: int = 20) -> str:
    """The comparison as Markdown: the verdict, a table per method, the differing episodes."""
    lines = [f"# {name_a} against {name_b}", ""]
    verdict = ("every matched episode the same" if result["different"] == 0
               else f"{result['different']} of {result['matched']} matched episodes differ")
    tolerance = result.get("sim_time_tolerance_s") or 0.0
    within = f"; simulated time within {tolerance:g} s" if tolerance > 0 else ""
    lines.append(f"{result['matched']} episodes matched: **{verdict}** (outcome fields: "
                 f"{', '.join(OUTCOME_FIELDS)}{within}).")
    gap = result.get("max_sim_time_gap_s")
    if gap:
        lines.append(f"Simulated time differs by up to {gap:.3f} s in a matched pair.")
    for side, name in (("only_a", name_a), ("only_b", name_b)):
        if result[side]:
            shown = ", ".join(result[side][:max_listed])
            more = f" and {len(result[side]) - max_listed} more" if len(result[side]) > max_listed else ""
            lines.append(f"Only in {name}: {len(result[side])} ({shown}{more}).")
    lines.append(f"Code: {name_a} {', '.join(result['codes']['a'])}; "
                 f"{name_b} {', '.join(result['codes']['b'])}.")
    lines += ["", "Per method, over the matched episodes (A = first directory, B = second):", "",
              "| method | episodes | same | success A / B | sims per success A / B | "
              "violations A / B | wall s A / B | B / A |", "|---|---|---|---|---|---|---|---|"]
    for m, p in result["methods"].items():
        a, b = p["a"], p["b"]
        lines.append(
            f"| {m} | {p['episodes']} | {p['same']} | {rate_or_dash(a['success_rate'])} / "
            f"{rate_or_dash(b['success_rate'])} | {count_or_dash(a['simulations_per_success'])} / "
            f"{count_or_dash(b['simulations_per_success'])} | {a['violations']} of {a['primitives']:,} / "
            f"{b['violations']} of {b['primitives']:,} | {count_or_dash(a['wall_time_s'])} / "
            f"{count_or_dash(b['wall_time_s'])} | {p['wall_ratio']:.2f} |")
    w = result["wall_time_s"]
    lines += ["", f"Summed episode wall time: {count_or_dash(w['a'])} s against {count_or_dash(w['b'])} s "
                  f"(B / A = {w['ratio']:.2f}); a sweep's own time also depends on its workers."]
    if result["differences"]:
        lines += ["", "Differing episodes (field: A -> B):", ""]
        for d in result["differences"][:max_listed]:
            fields = "; ".join(f"{f}: {va} -> {vb}" for f, (va, vb) in d["fields"].items())
            lines.append(f"- {d['episode']}: {fields}")
        if len(result["differences"]) > max_listed:
            lines.append(f"- and {len(result['differences']) - max_listed} more (--json lists all)")
    return "\n".join(lines) + "\n"


__all__ = ["MATCH_FIELDS", "OUTCOME_FIELDS", "TIME_FIELDS", "compare_rows", "episode_label",
           "match_key", "outcome_differences", "render_comparison"]
