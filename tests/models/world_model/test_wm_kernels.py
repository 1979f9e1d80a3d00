"""The compiled paths (models/world_model/kernels.py) agree with the numpy path they replace."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import ConfigError
from uamcts.models.world_model import kernels
from uamcts.models.world_model.checkpoint import load_checkpoint
from uamcts.models.world_model.inference import NumpyEnsemble
from uamcts.domain.vocabulary import NUM_ACTIONS

from optional import missing  # noqa: E402

if not kernels.AVAILABLE:  # numba is a dependency: only a broken install lacks it
    missing("numba is not installed", module_level=True)


@pytest.fixture(scope="module", params=["tiny", "shipped"])
def ensembles(request, tiny_ckpt):
    """(compiled, numpy-only) views of the same checkpoint: the tiny test model and the shipped
    default (its structure, residual skip and sizes are what the planner runs)."""
    path = tiny_ckpt[0] if request.param == "tiny" else None
    ckpt = load_checkpoint(path)
    compiled, plain = NumpyEnsemble(ckpt), NumpyEnsemble(ckpt)
    plain.use_kernel = False
    assert compiled.use_kernel
    return compiled, plain


def _assert_same(a, b):
    assert np.array_equal(a.next_facts, b.next_facts)
    assert np.allclose(a.p_success, b.p_success, atol=1e-5)
    assert np.allclose(a.u_wm, b.u_wm, atol=1e-5)
    assert np.allclose(a.next_features, b.next_features, atol=1e-4)


@pytest.mark.parametrize("batch", [1, 3, 6])
def test_small_batches_take_the_compiled_loop_and_agree_with_numpy(ensembles, tiny_data, batch):
    compiled, plain = ensembles
    assert batch <= compiled.KERNEL_MAX_BATCH
    for start in (0, 17, 40):
        s = slice(start, start + batch)
        _assert_same(compiled.predict(tiny_data.facts[s], tiny_data.features[s], tiny_data.actions[s]),
                     plain.predict(tiny_data.facts[s], tiny_data.features[s], tiny_data.actions[s]))


@pytest.mark.parametrize("batch", [40, 300])
def test_large_batches_with_the_compiled_first_layer_agree_with_numpy(ensembles, tiny_data, batch):
    """40 rows: one block with the compiled first layer; 300: three blocks of CHUNK rows."""
    compiled, plain = ensembles
    n = min(batch, tiny_data.facts.shape[0])
    rows = np.arange(batch) % n
    f, x, a = tiny_data.facts[rows], tiny_data.features[rows], tiny_data.actions[rows]
    _assert_same(compiled.predict(f, x, a), plain.predict(f, x, a))
    detailed = compiled.predict(f, x, a, details=True)
    assert detailed.member_success.shape == (compiled.K, batch)
    assert detailed.fact_probs.shape[0] == batch


def test_the_polynomial_exp_is_accurate_over_the_clipped_range():
    from numba import njit

    @njit
    def evaluate(x, out):
        for i in range(x.shape[0]):
            out[i] = kernels._exp(x[i])

    x = np.linspace(-30.0, 50.0, 200_001).astype(np.float32)
    out = np.empty_like(x)
    evaluate(x, out)
    exact = np.exp(x.astype(np.float64))
    assert np.max(np.abs(out - exact) / exact) < 5e-6


@pytest.mark.parametrize("bad", [-1, NUM_ACTIONS])
@pytest.mark.parametrize("batch", [1, 40])
def test_out_of_range_actions_are_refused_on_every_path(ensembles, tiny_data, bad, batch):
    compiled, _ = ensembles
    actions = tiny_data.actions[:batch].copy()
    actions[-1] = bad
    with pytest.raises(ConfigError, match="action ind"):
        compiled.predict(tiny_data.facts[:batch], tiny_data.features[:batch], actions)
