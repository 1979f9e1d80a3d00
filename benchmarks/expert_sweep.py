"""Sweep the scripted expert over tasks x seeds x layouts x robots (outside the test suite).

Every episode is ``uamcts.skills.expert.run_expert(task, seed, layout, robot, skill_config)``:
the symbolic optimal plan executed primitive by primitive in physics, stopping at the first
failed primitive. Episodes run in worker processes (``--workers``, default 2); the summary is
written as JSON (``--out``) and printed as a table, one row per (layout, robot, task):

- ``success_rate``: episodes whose goal held at the end;
- ``violation_kinds``: violation kind -> count, over all episodes; ``failures``: "action: kind"
  -> count (the primitive that stopped an episode and why);
- ``facts_match_fraction``: executed steps whose physics facts equal the symbolic prediction,
  over all executed steps;
- ``mean_wall_s``: mean wall time of an episode (including the kitchen build and reset).

    python benchmarks/expert_sweep.py --seeds 0-4 --out /tmp/sweep_galley.json
    python benchmarks/expert_sweep.py --layout l_shape --seeds 0-2
    python benchmarks/expert_sweep.py --robot UR5e --seeds 0-1 --tasks T1,T2
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time
import traceback
from collections import Counter

from uamcts.threads import limit_for_this_process


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0..4], ``"0,3,7"`` -> [0, 3, 7], mixed: ``"0-2,9"``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            lo, hi = part.split("-", 1)
            out.extend(range(int(lo), int(hi) + 1))
        else:
            out.append(int(part))
    if not out:
        raise SystemExit(f"no seeds in {text!r}")
    return out


def _episode(job: tuple[str, int, str, str, str, float | None]) -> dict:
    task, seed, layout, robot, grasp, timestep = job
    os.environ.setdefault("MUJOCO_GL", "egl")
    t0 = time.perf_counter()
    try:
        from uamcts.skills.config import SkillConfig
        from uamcts.skills.expert import run_expert

        r = run_expert(task, seed, layout, robot, SkillConfig(grasp_mode=grasp), timestep=timestep)
        fail = None
        if r.stopped_at is not None:
            last = r.trace[-1] if r.trace else {}
            fail = {"action": r.stopped_at, "violation": last.get("violation"),
                    "detail": last.get("detail", "")}
        return {"task": task, "seed": seed, "layout": layout, "robot": robot, "grasp": grasp,
                "success": r.success, "steps": r.steps, "plan_length": r.plan_length,
                "violation_kinds": r.violation_kinds, "facts_match_steps": r.facts_match_steps,
                "fact_mismatches": r.fact_mismatches, "wall_time_s": r.wall_time_s,
                "sim_time_s": r.sim_time_s, "physics_steps": r.physics_steps, "failure": fail,
                "error": None}
    except Exception as err:  # an exception is a bug in the stack: record it, go on
        return {"task": task, "seed": seed, "layout": layout, "robot": robot, "grasp": grasp,
                "success": False, "steps": 0, "plan_length": 0, "violation_kinds": {},
                "facts_match_steps": 0, "fact_mismatches": {}, "wall_time_s": time.perf_counter() - t0,
                "sim_time_s": 0.0, "physics_steps": 0, "failure": None,
                "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(limit=6)}


def summarise(episodes: list[dict]) -> dict:
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["layout"], e["robot"], e["task"]), []).append(e)
    rows = []
    for (layout, robot, task), eps in sorted(groups.items()):
        kinds: Counter = Counter()
        fails: Counter = Counter()
        mism: Counter = Counter()
        for e in eps:
            kinds.update(e["violation_kinds"])
            mism.update(e["fact_mismatches"])
            if e["failure"]:
                fails[f"{e['failure']['action']}: {e['failure']['violation']}"] += 1
            if e["error"]:
                fails[f"exception: {e['error'][:80]}"] += 1
        steps = sum(e["steps"] for e in eps)
        rows.append({
            "layout": layout, "robot": robot, "task": task, "episodes": len(eps),
            "seeds": sorted(e["seed"] for e in eps),
            "success_rate": sum(e["success"] for e in eps) / len(eps),
            "violation_kinds": dict(kinds), "failures": dict(fails),
            "facts_match_fraction": (sum(e["facts_match_steps"] for e in eps) / steps) if steps else 0.0,
            "fact_mismatches": dict(mism),
            "mean_wall_s": sum(e["wall_time_s"] for e in eps) / len(eps),
            "mean_sim_s": sum(e["sim_time_s"] for e in eps) / len(eps),
            "mean_steps": steps / len(eps),
            "mean_plan_length": sum(e["plan_length"] for e in eps) / len(eps),
        })
    return {"rows": rows}


def format_table(summary: dict) -> str:
    head = f"{'layout':<8} {'robot':<6} {'task':<4} {'n':>2} {'success':>7} {'facts':>6} {'wall_s':>7} {'steps':>9}  failures"
    lines = [head, "-" * len(head)]
    for r in summary["rows"]:
        fails = ", ".join(f"{k} x{v}" for k, v in sorted(r["failures"].items())) or "-"
        lines.append(
            f"{r['layout']:<8} {r['robot']:<6} {r['task']:<4} {r['episodes']:>2} {r['success_rate']:>7.0%} "
            f"{r['facts_match_fraction']:>6.0%} {r['mean_wall_s']:>7.1f} "
            f"{r['mean_steps']:>4.1f}/{r['mean_plan_length']:<4.1f}  {fails}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="T1,T2,T3,T4,T5", help="comma-separated task ids (default: T1-T5)")
    p.add_argument("--seeds", default="0-4", help="seeds: 0-4, 0,3,7 or mixed (default: 0-4)")
    p.add_argument("--layout", default="galley", help="comma-separated layouts (default: galley)")
    p.add_argument("--robot", default="Panda", help="comma-separated robots (default: Panda)")
    p.add_argument("--grasp", default="physical", help="grasp mode: physical (default) or assisted")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default: 2)")
    p.add_argument("--timestep", type=float, default=None,
                   help="physics step in seconds (default: the kitchen's, 0.004)")
    p.add_argument("--out", default=None, help="JSON summary file")
    args = p.parse_args(argv)

    jobs = [(t, s, lay, rob, args.grasp, args.timestep)
            for lay in args.layout.split(",") for rob in args.robot.split(",")
            for t in args.tasks.split(",") for s in parse_seeds(args.seeds)]
    t0 = time.perf_counter()
    episodes: list[dict] = []
    ctx = mp.get_context("spawn")  # fresh interpreters: no GL or MuJoCo state shared by fork
    with ctx.Pool(max(1, args.workers), maxtasksperchild=4, initializer=limit_for_this_process) as pool:
        for e in pool.imap_unordered(_episode, jobs):
            episodes.append(e)
            status = "ok" if e["success"] else (e["error"] or f"failed at {e['failure']}")
            print(f"[{len(episodes)}/{len(jobs)}] {e['layout']} {e['robot']} {e['task']} seed {e['seed']}: "
                  f"{status} ({e['wall_time_s']:.1f} s)", file=sys.stderr, flush=True)
    episodes.sort(key=lambda e: (e["layout"], e["robot"], e["task"], e["seed"]))
    summary = summarise(episodes)
    summary["episodes"] = episodes
    summary["config"] = {k: v for k, v in vars(args).items()}
    summary["wall_s"] = time.perf_counter() - t0
    if args.out:
        with open(args.out, "w") as f:
            json.dump(summary, f, indent=1)
    print(format_table(summary))
    print(f"\n{len(episodes)} episodes in {summary['wall_s']:.0f} s with {args.workers} workers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
