"""Action probes (collect --probes), schema 1 datasets, and the all_actions evaluation subset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import ConfigError, DatasetError
from uamcts.models.world_model import collect as C
from uamcts.models.world_model.dataset import load_dataset, read_manifest
from uamcts.domain import rules as D
from uamcts.domain.vocabulary import NUM_ACTIONS


def _collect(out, n=600, probes=3, **kw):
    kw.setdefault("shard_size", 250)
    return C.collect(out, n, source="symbolic", progress=False, command="test",
                     policy=C.PolicyConfig(probes=probes), **kw)


def test_probes_are_the_symbolic_truth_and_do_not_move_the_episode(tmp_path):
    m = _collect(tmp_path / "d")
    data, _ = load_dataset(tmp_path / "d", verify=True)
    assert len(data) == 600 and m["counts"]["probes"] == int(data.probe.sum()) > 300
    for i in np.flatnonzero(data.probe):
        nxt, v, _ = D.apply(data.facts[i], int(data.actions[i]))
        assert (v is None) == bool(data.success[i])
        assert (data.next_facts[i] == (nxt if v is None else data.facts[i])).all()
        if v is not None:
            assert np.array_equal(data.next_features[i], data.features[i])
    # probes sit at a trajectory state: same episode, step and state as the trajectory row
    traj = {(int(e), int(s)): i for i, (e, s, p) in enumerate(zip(data.episode, data.step, data.probe)) if not p}
    for i in np.flatnonzero(data.probe):
        j = traj[(int(data.episode[i]), int(data.step[i]))]
        assert (data.facts[i] == data.facts[j]).all() and np.array_equal(data.features[i], data.features[j])
    # the trajectory itself is contiguous: each next state is the following state
    for rows in data.episode_slices():
        assert not data.probe[rows].any()
        for a, b in zip(rows[:-1], rows[1:]):
            assert (data.next_facts[a] == data.facts[b]).all()
    # every visited state gets distinct probes (without replacement)
    for (e, s), j in list(traj.items())[:50]:
        acts = data.actions[(data.episode == e) & (data.step == s) & data.probe]
        assert len(set(acts.tolist())) == len(acts) <= 3


def test_probes_are_deterministic_and_refused_in_physics(tmp_path):
    a = _collect(tmp_path / "a")
    b = _collect(tmp_path / "b", workers=2)
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]]
    with pytest.raises(ConfigError, match="symbolic source"):
        C.collect(tmp_path / "p", 10, source="physics", progress=False, policy=C.PolicyConfig(probes=2))
    with pytest.raises(ConfigError):
        C.PolicyConfig(probes=NUM_ACTIONS + 1)
    with pytest.raises(DatasetError, match="another configuration"):
        _collect(tmp_path / "a", probes=1)


def test_schema_1_datasets_load_but_are_not_extended(tmp_path):
    from safetensors.numpy import load_file, save_file
    from safetensors import safe_open

    d = tmp_path / "d"
    _collect(d, probes=0)
    m = read_manifest(d)
    m["schema_version"] = 1
    for s in m["shards"]:  # make it a schema-1 dataset: no probe column
        p = d / s["file"]
        with safe_open(str(p), framework="numpy") as f:
            md = f.metadata()
        t = load_file(str(p))
        t.pop("probe")
        h = json.loads(md["uamcts"])
        h["schema_version"] = 1
        save_file(t, str(p), metadata={"uamcts": json.dumps(h)})
        s.pop("sha256")
    (d / "dataset.json").write_text(json.dumps(m))
    data, _ = load_dataset(d)
    assert len(data) == 600 and not data.probe.any()
    with pytest.raises(DatasetError, match="schema-1"):
        _collect(d, probes=0)
    m["schema_version"] = 99
    (d / "dataset.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="schema version 99"):
        load_dataset(d)


def test_all_action_subset_and_metrics(tiny_ckpt):
    from uamcts.models.world_model.checkpoint import load_checkpoint
    from uamcts.models.world_model.heldout import all_action_metrics, all_action_set
    from uamcts.models.world_model.inference import NumpyEnsemble
    from uamcts.domain.tasks import TASKS

    data = all_action_set(seeds=1, seed=0, layouts=("galley",))
    assert len(data) % NUM_ACTIONS == 0 and data.probe.all()
    assert {e["task"] for e in data.episodes} == {t.id for t in TASKS}
    for i in range(0, len(data), 97):
        assert (D.precondition_failure(data.facts[i], int(data.actions[i])) is None) == bool(data.success[i])
    m = all_action_metrics(NumpyEnsemble(load_checkpoint(tiny_ckpt[0])), data)
    assert m["queries"] == len(data) and m["states"] * NUM_ACTIONS == len(data)
    for k in ("p_success_auroc", "p_success_accuracy", "feasible_exact_match", "u_wm_error_auroc"):
        assert m[k] is None or 0.0 <= m[k] <= 1.0
    assert 0.0 < m["feasible_rate"] < 0.5


def test_training_resamples_probes_to_a_share(tmp_path):
    from uamcts.models.world_model.network import WMConfig
    from uamcts.models.world_model.train import TrainConfig, train

    data = C.generate(C.Job("train", 0, 1500, 0, "symbolic", C.PolicyConfig(probes=4)))
    assert data.probe.mean() > 0.7
    m = train(data, tmp_path / "ck", config=WMConfig(members=2, hidden=(16, 16), feature_hidden=(16, 16)),
              train_config=TrainConfig(epochs=2, batch_size=64, eval_every=20, time_budget_s=60, threads=1,
                                       probe_fraction=0.3),
              progress=False, command="test")
    assert m["steps"] > 0 and (tmp_path / "ck" / "model.safetensors").is_file()
    with pytest.raises(ConfigError):
        TrainConfig(probe_fraction=1.0)
