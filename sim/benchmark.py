"""Speed of the physics kitchen, for ``uamcts bench`` (never asserted by tests).

:func:`measure` returns a flat dict of numbers, all on the default layout (galley) and robot:

- ``kitchen_cold_build_s``: :func:`~uamcts.sim.kitchen_model.build_kitchen_model` (robosuite
  modelling API -> XML -> ``MjModel``) in a fresh ``python`` subprocess, so nothing is cached;
  the imports are timed apart as ``kitchen_import_s`` and are not included. Best of the runs.
- ``kitchen_warm_build_s``: ``Kitchen()`` once the model is cached (model copy + ``MjData`` +
  indices), mean.
- ``kitchen_reset_s``: ``Kitchen.reset_task(get_task("T1"), seed)`` (sampling, placement and
  0.4 s of settling physics), mean over a few seeds.
- ``mj_step_us``: one ``mujoco.mj_step`` after a T1 reset with the robot held still by its servo
  (the servo is applied outside the timed call); ``mj_step_us_no_contact``: the same with contacts
  disabled (``mjDSBL_CONTACT``), which shows what collision costs; ``kitchen_step_us``: one
  ``Kitchen.step`` (servo + mj_step + object-state rules), per physics step;
  ``mj_step_ncon``: the number of contacts in that state.
- ``render_ms``: one 128x128 frame from the ``overview`` camera with
  :class:`~uamcts.sim.render.KitchenRenderer`, shadows off, after warm-up, median frame
  (llvmpipe frame times are noisy on a shared machine);
  ``render_ms_shadows``: the same with the shadow flag on, frames interleaved with the first.
  (The kitchen's lights are built with ``castshadow="false"``, so the two are alike unless a
  light casts shadows.) If no GL backend opens, ``render_error`` says why and the rest stands.
- ``state_read_us``: :func:`~uamcts.sim.predicates.read_state` (facts + features), mean.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

import mujoco
import numpy as np

_COLD_SNIPPET = r"""
import json, time
t0 = time.perf_counter()
from uamcts.sim.kitchen_model import build_kitchen_model
t1 = time.perf_counter()
km = build_kitchen_model()
t2 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "build_s": t2 - t1, "nbody": km.model.nbody,
                  "ngeom": km.model.ngeom, "nv": km.model.nv}))
"""


def cold_build(runs: int = 1, timeout: float = 120.0) -> dict[str, float]:
    """Build the kitchen model in ``runs`` fresh interpreters; best build and import times."""
    builds, imports, info = [], [], {}
    for _ in range(runs):
        proc = subprocess.run([sys.executable, "-c", _COLD_SNIPPET], capture_output=True,
                              text=True, timeout=timeout, env=dict(os.environ))
        if proc.returncode != 0:
            raise RuntimeError(f"cold build subprocess failed: {proc.stderr.strip()[-400:]}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        builds.append(info["build_s"])
        imports.append(info["import_s"])
    return {"kitchen_cold_build_s": min(builds), "kitchen_import_s": min(imports),
            "kitchen_nbody": info["nbody"], "kitchen_ngeom": info["ngeom"], "kitchen_nv": info["nv"]}


def _mean_time(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def _step_us(kitchen, steps: int, contacts: bool) -> float:
    """Mean mj_step in microseconds from the current state (restored afterwards)."""
    m, d = kitchen.model, kitchen.data
    snap = kitchen.snapshot()
    saved = m.opt.disableflags
    if not contacts:
        m.opt.disableflags = saved | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        kitchen.servo.hold_current()
        total = 0.0
        for _ in range(steps):
            kitchen.servo.apply()
            t0 = time.perf_counter()
            mujoco.mj_step(m, d)
            total += time.perf_counter() - t0
    finally:
        m.opt.disableflags = saved
        kitchen.restore(snap)
    return total / steps * 1e6


def measure(quick: bool = False) -> dict[str, Any]:
    """Kitchen build, reset, physics, render and state-read figures (see the module doc)."""
    from uamcts.sim.kitchen import Kitchen
    from uamcts.sim.kitchen_model import build_kitchen_model
    from uamcts.sim.predicates import read_state
    from uamcts.domain.tasks import get_task

    res: dict[str, Any] = {}
    res.update(cold_build(runs=1 if quick else 3))

    build_kitchen_model()  # warm the per-process cache
    Kitchen()  # first instance pays one-off imports/initialisation
    n_warm = 2 if quick else 5
    res["kitchen_warm_build_s"] = _mean_time(Kitchen, n_warm)

    kitchen = Kitchen()
    task = get_task("T1")
    seeds = list(range(2 if quick else 5))
    res["kitchen_reset_s"] = _mean_time(lambda it=iter(seeds): kitchen.reset_task(task, next(it)),
                                        len(seeds))
    kitchen.reset_task(task, 0)

    steps = 300 if quick else 2000
    _step_us(kitchen, 50, True)  # warm-up
    res["mj_step_us"] = _step_us(kitchen, steps, True)
    res["mj_step_us_no_contact"] = _step_us(kitchen, steps, False)
    res["mj_step_ncon"] = int(kitchen.data.ncon)
    snap = kitchen.snapshot()
    kitchen.servo.hold_current()
    n_ks = 20 if quick else 100
    t0 = time.perf_counter()
    kitchen.step(n_ks * 10)
    res["kitchen_step_us"] = (time.perf_counter() - t0) / (n_ks * 10) * 1e6
    kitchen.restore(snap)

    n_read = 50 if quick else 500
    read_state(kitchen)
    res["state_read_us"] = _mean_time(lambda: read_state(kitchen), n_read) * 1e6

    res.update(_render(kitchen, frames=5 if quick else 30))
    res["kitchen_bench_config"] = {
        "layout": kitchen.config.layout, "robot": kitchen.config.robot, "task": task.id,
        "reset_seeds": len(seeds), "steps": steps, "render_size": [128, 128],
        "camera": "overview", "quick": quick,
    }
    return res


def _render(kitchen, frames: int) -> dict[str, Any]:
    """Median 128x128 overview frame without and with shadows, frames interleaved so that a
    neighbour's load on the cores hits both figures alike."""
    from uamcts.sim.render import KitchenRenderer

    out: dict[str, Any] = {}
    renderers = []
    try:
        renderers = [KitchenRenderer(kitchen, 128, 128, shadows=s) for s in (False, True)]
        for r in renderers:
            for _ in range(3):  # warm-up: context, textures, first upload
                r.render("overview")
        times: list[list[float]] = [[], []]
        for _ in range(frames):
            for i, r in enumerate(renderers):
                t0 = time.perf_counter()
                r.render("overview")
                times[i].append(time.perf_counter() - t0)
        out["render_ms"] = float(np.median(times[0])) * 1e3
        out["render_ms_shadows"] = float(np.median(times[1])) * 1e3
    except Exception as err:  # no GL backend here: the rest of the section still stands
        out["render_error"] = f"{type(err).__name__}: {err}"[:300]
    finally:
        for r in renderers:
            r.close()
    out["render_backend"] = os.environ.get("MUJOCO_GL", "")
    return out


if __name__ == "__main__":  # python -m uamcts.sim.benchmark [--quick]
    print(json.dumps(measure(quick="--quick" in sys.argv), indent=1))
