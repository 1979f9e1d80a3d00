"""Speed of world-model inference, for ``uamcts bench --json`` (never asserted by tests).

:func:`measure` returns flat figures:

- ``wm_batch_transitions_per_s``: transitions per second of the planner's path
  (:class:`~.inference.NumpyEnsemble`) at batch 256: numpy's matrix products in 128-row blocks,
  the first layer compiled (:mod:`.kernels`);
- ``wm_single_transition_us``: microseconds of one transition (batch 1) on the planner's path:
  the compiled loop of :mod:`.kernels`;
- ``wm_numpy_batch_transitions_per_s`` / ``wm_numpy_single_transition_us``: the same with the
  compiled parts switched off (numpy only: what runs where numba is missing);
- ``wm_torch_batch_transitions_per_s`` / ``wm_torch_single_transition_us``: the same through
  ``torch.inference_mode`` (the comparison the numpy path was chosen on);
- ``wm_step_single_us`` / ``wm_step_expand_us``: the planner adapter
  (:class:`~.inference.EnsembleWorldModel.step` over State objects, next States included) for one
  transition and for one expansion (every action from one state, batch = number of actions);
- ``wm_checkpoint``: which checkpoint was measured; its config goes under ``config``.

Inputs are real states from the symbolic source (a few hundred transitions of the exploration
policy). Timings are the median of 5 repeats of a timed loop.
"""

from __future__ import annotations

import time

import numpy as np


def _median_time(fn, n: int, repeats: int = 5) -> float:
    for _ in range(max(3, n // 20)):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t) / n)
    return float(np.median(times))


def _inputs(n: int = 512):
    from .collect import Job, generate

    return generate(Job("unseen_seeds", 999, n, 0, "symbolic"))


def measure(quick: bool = False, checkpoint=None) -> dict:
    from uamcts.domain.vocabulary import NUM_ACTIONS

    from .checkpoint import load_checkpoint
    from .inference import EnsembleWorldModel, NumpyEnsemble, TorchEnsemble, _fast_states

    ckpt = load_checkpoint(checkpoint)
    npm, tm = NumpyEnsemble(ckpt), TorchEnsemble(ckpt)
    data = _inputs(512)
    B = 256
    f, x, a = data.facts[:B], data.features[:B], data.actions[:B]
    f1, x1, a1 = data.facts[:1], data.features[:1], data.actions[:1]
    n_single = 1000 if quick else 10000
    n_batch = 20 if quick else 200
    out: dict = {}
    t = _median_time(lambda: npm.predict(f, x, a), n_batch)
    out["wm_batch_transitions_per_s"] = round(B / t)
    out["wm_single_transition_us"] = round(_median_time(lambda: npm.predict(f1, x1, a1), n_single) * 1e6, 2)
    plain = NumpyEnsemble(ckpt)
    plain.use_kernel = False
    t = _median_time(lambda: plain.predict(f, x, a), n_batch)
    out["wm_numpy_batch_transitions_per_s"] = round(B / t)
    out["wm_numpy_single_transition_us"] = round(
        _median_time(lambda: plain.predict(f1, x1, a1), n_single // 2) * 1e6, 2)
    t = _median_time(lambda: tm.predict(f, x, a), max(5, n_batch // 4))
    out["wm_torch_batch_transitions_per_s"] = round(B / t)
    out["wm_torch_single_transition_us"] = round(
        _median_time(lambda: tm.predict(f1, x1, a1), max(200, n_single // 10)) * 1e6, 2)
    wm = EnsembleWorldModel(npm)
    states = _fast_states(data.facts[:1].copy(), data.features[:1].copy())
    out["wm_step_single_us"] = round(_median_time(lambda: wm.step(states, a1), n_single) * 1e6, 2)
    expand = states * NUM_ACTIONS
    acts = np.arange(NUM_ACTIONS)
    out["wm_step_expand_us"] = round(_median_time(lambda: wm.step(expand, acts), n_single // 10) * 1e6, 1)
    out["wm_checkpoint"] = str(ckpt.path.parent.name if ckpt.path else "?")
    out["config"] = {"checkpoint": str(ckpt.path), "source": ckpt.source, **ckpt.config.to_dict(),
                     "batch": B, "expand_batch": NUM_ACTIONS, "quick": quick,
                     "compiled": bool(npm.use_kernel), "kernel_max_batch": npm.KERNEL_MAX_BATCH,
                     "block_rows": npm.CHUNK}
    return out


__all__ = ["measure"]
