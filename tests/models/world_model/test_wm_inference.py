"""The numpy inference paths agree; the planner adapter honours the WorldModel protocol."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.models.world_model.checkpoint import load_checkpoint
from uamcts.models.world_model.inference import EnsembleWorldModel, NumpyEnsemble, load_world_model
from uamcts.planner.protocols import WorldModel
from uamcts.domain.state import State
from uamcts.domain.vocabulary import NUM_ACTIONS


@pytest.fixture(scope="module")
def model(tiny_ckpt):
    return NumpyEnsemble(load_checkpoint(tiny_ckpt[0]))


def test_small_and_batched_paths_agree(model, tiny_data):
    n = 40
    full = model.predict(tiny_data.facts[:n], tiny_data.features[:n], tiny_data.actions[:n], details=True)
    for i in range(0, n, 7):
        one = model.predict(tiny_data.facts[i], tiny_data.features[i], tiny_data.actions[i:i + 1], details=True)
        assert np.array_equal(one.next_facts[0], full.next_facts[i])
        assert np.allclose(one.p_success[0], full.p_success[i], atol=1e-6)
        assert np.allclose(one.u_wm[0], full.u_wm[i], atol=1e-6)
        assert np.allclose(one.next_features[0], full.next_features[i], atol=1e-5)
        assert np.allclose(one.fact_probs[0], full.fact_probs[i], atol=1e-6)


def test_one_state_all_actions_broadcast_path_agrees(model, tiny_data):
    acts = np.arange(NUM_ACTIONS)
    for i in (0, 11, 29):
        fb = np.broadcast_to(tiny_data.facts[i], (NUM_ACTIONS, tiny_data.facts.shape[1]))
        xb = np.broadcast_to(tiny_data.features[i], (NUM_ACTIONS, tiny_data.features.shape[1]))
        same = model.predict(fb, xb, acts, details=True)
        full = model.predict(np.ascontiguousarray(fb), np.ascontiguousarray(xb), acts, details=True)
        assert np.array_equal(same.next_facts, full.next_facts)
        assert np.allclose(same.p_success, full.p_success, atol=1e-6)
        assert np.allclose(same.u_wm, full.u_wm, atol=1e-6)
        assert np.allclose(same.next_features, full.next_features, atol=1e-5)
        assert np.allclose(same.fact_probs, full.fact_probs, atol=1e-6)


def test_probabilities_and_disagreement_are_well_formed(model, tiny_data):
    p = model.predict(tiny_data.facts[:500], tiny_data.features[:500], tiny_data.actions[:500], details=True)
    assert ((p.p_success >= 0) & (p.p_success <= 1)).all()
    assert (p.u_wm >= 0).all() and np.isfinite(p.u_wm).all()
    assert ((p.fact_probs >= 0) & (p.fact_probs <= 1 + 1e-6)).all()
    assert (p.fact_probs > 0.5).sum(1).min() >= 1  # the robot is somewhere


def test_adapter_implements_the_planner_protocol(tiny_ckpt, tiny_data):
    wm = load_world_model(tiny_ckpt[0])
    assert isinstance(wm, WorldModel) and wm.num_actions == NUM_ACTIONS
    s = State(tiny_data.facts[0], tiny_data.features[0])
    nxt, p, u = wm.step([s] * NUM_ACTIONS, np.arange(NUM_ACTIONS))
    assert len(nxt) == NUM_ACTIONS and all(isinstance(x, State) for x in nxt)
    assert p.shape == (NUM_ACTIONS,) and u.shape == (NUM_ACTIONS,)
    # next States behave like constructed ones: key, equality, read-only arrays
    ref = State(nxt[3].facts.copy(), nxt[3].features.copy())
    assert nxt[3] == ref and nxt[3].key == ref.key and hash(nxt[3]) == hash(ref)
    assert not nxt[3].facts.flags.writeable
    pair, _, _ = wm.step([s, nxt[0]], [0, 1])
    assert len(pair) == 2
    with pytest.raises(Exception):
        wm.step([s], [NUM_ACTIONS])


def test_planner_searches_with_the_learned_model(tiny_ckpt, tiny_data):
    from uamcts.planner import Planner, PlannerConfig

    wm = EnsembleWorldModel.load(tiny_ckpt[0])
    root = State(tiny_data.facts[0], tiny_data.features[0])
    result = Planner(PlannerConfig(num_simulations=20, horizon=5, transpositions=True)).search(root, wm)
    assert 0 <= result.action < NUM_ACTIONS


def test_torch_backend_loads(tiny_ckpt, tiny_data):
    wm = load_world_model(tiny_ckpt[0], backend="torch")
    nxt, p, u = wm.step([State(tiny_data.facts[0], tiny_data.features[0])], [0])
    assert len(nxt) == 1 and 0 <= p[0] <= 1


def test_disagreement_is_higher_out_of_distribution(model, tiny_data):
    n = 500
    ind = model.predict(tiny_data.facts[:n], tiny_data.features[:n], tiny_data.actions[:n]).u_wm
    rng = np.random.default_rng(0)
    ood_facts = rng.random((n, tiny_data.facts.shape[1])) < 0.3  # impossible fact vectors
    ood_feats = tiny_data.features[:n] + rng.normal(0, 3.0, tiny_data.features[:n].shape).astype(np.float32)
    ood = model.predict(ood_facts, ood_feats, tiny_data.actions[:n]).u_wm
    assert np.median(ood) > 2 * np.median(ind)
    assert ood.mean() > ind.mean()


@pytest.mark.parametrize("kw", [dict(features_to_facts=True), dict(heads="bernoulli"), dict(residual=False)])
def test_variants_agree_between_numpy_and_torch(kw, tiny_data, tmp_path):
    from uamcts.models.world_model.inference import TorchEnsemble
    from uamcts.models.world_model.network import WMConfig
    from uamcts.models.world_model.train import TrainConfig, train

    d = tiny_data.subset(np.arange(600))
    train(d, tmp_path / "v", config=WMConfig(members=2, hidden=(16,), feature_hidden=(8,), **kw),
          train_config=TrainConfig(epochs=1, batch_size=64, threads=1), progress=False)
    ck = load_checkpoint(tmp_path / "v")
    a = NumpyEnsemble(ck).predict(d.facts[:50], d.features[:50], d.actions[:50])
    b = TorchEnsemble(ck).predict(d.facts[:50], d.features[:50], d.actions[:50])
    one = NumpyEnsemble(ck).predict(d.facts[7], d.features[7], d.actions[7:8])
    assert np.array_equal(a.next_facts, b.next_facts) and np.array_equal(one.next_facts[0], a.next_facts[7])
    assert np.allclose(a.u_wm, b.u_wm, atol=1e-5) and np.allclose(one.u_wm[0], a.u_wm[7], atol=1e-5)
    assert np.allclose(a.next_features, b.next_features, atol=1e-4)
