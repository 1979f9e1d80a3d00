"""Speed of the primitives in physics, for ``uamcts bench --only skills`` (never asserted by tests).

:func:`measure` returns a flat dict, on the galley layout with the Panda:

- ``mj_step_us``: one bare ``mujoco.mj_step`` after a T1 reset (seed 0), the robot held still by
  its servo (the servo is applied outside the timed call). With the kitchen section in the same
  run it is reported as ``skills.mj_step_us``.
- The T1 expert episode (seed 0): the symbolic optimal plan, executed through
  :class:`~uamcts.skills.executor.Executor` exactly as ``run_expert`` does, with each primitive
  timed:

  * ``expert_episode_wall_s``: the whole episode (environment build, reset, search, every
    primitive); ``expert_success``; ``expert_physics_steps``; ``expert_sim_s`` (simulated time);
  * ``executor_overhead_ratio``: the summed ``Outcome.wall_time_s`` of the primitives that moved
    divided by the summed wall time of their bare ``mj_step`` calls
    (``Motion.physics_seconds``); 1.0 would mean the executor costs nothing beyond physics.
    The rest is IK, path planning with collision checks, the servo and the monitors;
  * ``primitive_wall_s.<verb>``: mean wall seconds of one primitive of that verb (flattened:
    ``uamcts bench`` moves dict values into ``meta.config``), with ``primitive_ratio.<verb>``
    the same overhead ratio per verb;
  * ``expert_episode_partial``: True in quick mode, where only the first
    ``QUICK_PLAN_STEPS`` steps of the plan run (then ``expert_success`` is whether those
    steps all succeeded, not the task).
- ``primitive_wall_s.slice`` (with its ratio and count), full mode only: T1 has no slice, so the
  T2 seed-0 expert episode runs too and its slice is reported; the other figures stay T1's.
- ``ik_solve_ms``: one :meth:`ArmIK.solve` (warm-started from home) to a reachable target 10 cm
  in front of and 5 cm below the hand at home, mean.
- ``ik_solve_iters``: the mean iterations it took.
- ``render_ms``: one 128x128 ``overview`` frame with :class:`KitchenRenderer` (no shadows), after
  warm-up, median; if no GL backend opens, ``render_error`` says why and the rest stands.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict
from typing import Any

import mujoco
import numpy as np

QUICK_PLAN_STEPS = 4
TASK, SEED, LAYOUT, ROBOT = "T1", 0, "galley", "Panda"
SLICE_TASK = "T2"  # T1 does not slice


def _mj_step_us(kitchen, steps: int) -> float:
    m, d = kitchen.model, kitchen.data
    snap = kitchen.snapshot()
    try:
        kitchen.servo.hold_current()
        for _ in range(50):  # warm-up
            kitchen.servo.apply()
            mujoco.mj_step(m, d)
        total = 0.0
        for _ in range(steps):
            kitchen.servo.apply()
            t0 = time.perf_counter()
            mujoco.mj_step(m, d)
            total += time.perf_counter() - t0
    finally:
        kitchen.restore(snap)
    return total / steps * 1e6


def _ik(kitchen, n: int) -> dict[str, float]:
    from uamcts.skills.ik import ArmIK

    ik = ArmIK(kitchen)
    home = np.array(kitchen.robot_spec.home, float)
    pos, R = ik.forward(home)
    yaw = kitchen.base_pose().yaw
    target = pos + np.array([0.10 * np.cos(yaw), 0.10 * np.sin(yaw), -0.05])
    ik.sync(home)
    ik.solve(target, R)  # warm-up
    total, iters, errs = 0.0, 0, []
    for _ in range(n):
        ik.sync(home)
        t0 = time.perf_counter()
        r = ik.solve(target, R)
        total += time.perf_counter() - t0
        iters += r.iterations
        errs.append(r.position_error)
    return {"ik_solve_ms": total / n * 1e3, "ik_solve_iters": iters / n,
            "ik_solve_position_error_mm": float(np.max(errs)) * 1e3}


def _render(kitchen, frames: int) -> dict[str, Any]:
    from uamcts.sim.render import KitchenRenderer

    out: dict[str, Any] = {}
    r = None
    try:
        r = KitchenRenderer(kitchen, 128, 128)
        for _ in range(3):
            r.render("overview")
        times = []
        for _ in range(frames):
            t0 = time.perf_counter()
            r.render("overview")
            times.append(time.perf_counter() - t0)
        out["render_ms"] = float(np.median(times)) * 1e3
    except Exception as err:  # no GL backend: the rest of the section still stands
        out["render_error"] = f"{type(err).__name__}: {err}"[:300]
    finally:
        if r is not None:
            r.close()
    return out


def expert_episode(max_steps: int | None = None, task: str = TASK) -> dict[str, Any]:
    """The seed-0 expert episode of ``task`` with every primitive timed (see the module doc)."""
    from uamcts.skills.env import KitchenEnv
    from uamcts.domain.astar import search

    t0 = time.perf_counter()
    env = KitchenEnv(task, layout=LAYOUT, robot=ROBOT)
    _, info = env.reset(seed=SEED)
    plan = search(info["initial"].facts(), env.task.goal).plan
    steps_run = plan if max_steps is None else plan[:max_steps]
    # the world's own executor, the one env.step runs (a second one would time nothing)
    motion = env.executor.motion
    wall: dict[str, list[float]] = defaultdict(list)
    phys: dict[str, list[float]] = defaultdict(list)
    physics_steps = 0
    success = False
    all_ok = True
    stopped = None
    for a in steps_run:
        before = motion.physics_seconds
        _, _, done, _, step_info = env.step(a.index)
        o = step_info["outcome"]
        physics_steps += o.physics_steps
        if o.physics_steps > 0:  # a primitive that moved (not a no-op or a precondition failure)
            wall[a.verb.value].append(o.wall_time_s)
            phys[a.verb.value].append(motion.physics_seconds - before)
        success = bool(step_info["success"])
        if not o.success:
            all_ok = False
            stopped = f"{a.name}: {o.violation.value if o.violation else '?'} {o.detail}"
            break
    episode_wall = time.perf_counter() - t0
    sim_s = physics_steps * env.kitchen.model.opt.timestep
    env.close()
    out: dict[str, Any] = {
        "expert_episode_wall_s": episode_wall,
        "expert_success": success if max_steps is None else all_ok,
        "expert_physics_steps": int(physics_steps),
        "expert_sim_s": sim_s,
        "expert_plan_steps_run": len(steps_run) if stopped is None else steps_run.index(a) + 1,
        "expert_plan_length": len(plan),
        "expert_episode_partial": max_steps is not None and max_steps < len(plan),
    }
    if stopped:
        out["expert_stopped_at"] = stopped[:200]
    total_wall = sum(sum(v) for v in wall.values())
    total_phys = sum(sum(v) for v in phys.values())
    out["executor_overhead_ratio"] = total_wall / total_phys if total_phys > 0 else float("nan")
    out["expert_primitives_wall_s"] = total_wall
    out["expert_mj_step_wall_s"] = total_phys
    for verb in sorted(wall):
        out[f"primitive_wall_s.{verb}"] = float(np.mean(wall[verb]))
        out[f"primitive_ratio.{verb}"] = float(sum(wall[verb]) / max(sum(phys[verb]), 1e-12))
        out[f"primitive_count.{verb}"] = len(wall[verb])
    return out


def measure(quick: bool = False) -> dict[str, Any]:
    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.domain.tasks import get_task

    res: dict[str, Any] = {}
    kitchen = Kitchen(KitchenConfig(layout=LAYOUT, robot=ROBOT))
    kitchen.reset_task(get_task(TASK), SEED)
    res["mj_step_us"] = _mj_step_us(kitchen, 300 if quick else 2000)
    res.update(_ik(kitchen, 20 if quick else 200))
    res.update(_render(kitchen, 5 if quick else 30))
    res.update(expert_episode(QUICK_PLAN_STEPS if quick else None))
    if not quick:  # the one verb T1 lacks
        t2 = expert_episode(task=SLICE_TASK)
        res.update({k: v for k, v in t2.items() if k.endswith(".slice")})
    res["skills_bench_config"] = {"task": TASK, "slice_task": None if quick else SLICE_TASK,
                                  "seed": SEED, "layout": LAYOUT, "robot": ROBOT,
                                  "quick": quick, "quick_plan_steps": QUICK_PLAN_STEPS,
                                  "grasp_mode": "assisted", "render_size": [128, 128],
                                  "MUJOCO_GL": os.environ.get("MUJOCO_GL", "")}
    return res


if __name__ == "__main__":  # python -m uamcts.skills.benchmark [--quick]
    print(json.dumps(measure(quick="--quick" in sys.argv), indent=1, default=str))
