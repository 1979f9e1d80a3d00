"""Collection: the policy, the manifest, resuming after a kill, parallel workers, the physics guard."""

from __future__ import annotations

import importlib.util
import json
import sys
import types

import numpy as np
import pytest

from uamcts.errors import DatasetError
from uamcts.models.world_model import collect as C
from uamcts.models.world_model.dataset import load_dataset, read_manifest
from uamcts.domain.tasks import EVALUATION_TRIPLES, TASK_IDS
from uamcts.domain.vocabulary import vocabulary_hash


def _collect(out, n=400, **kw):
    kw.setdefault("shard_size", 150)
    return C.collect(out, n, source="symbolic", progress=False, command="test", **kw)


def test_manifest_and_counts(tmp_path):
    m = _collect(tmp_path / "d")
    assert m["complete"] and m["source"] == "symbolic" and m["schema_version"] == 2
    assert m["vocabulary_hash"] == vocabulary_hash()
    assert m["commands"] == ["test"]
    assert m["counts"]["transitions"] == 400 and len(m["shards"]) == 3
    data, _ = load_dataset(tmp_path / "d", verify=True)
    assert len(data) == 400
    assert m["counts"]["successes"] == int(data.success.sum())


def test_training_episodes_never_use_t1_t5(tmp_path):
    data, _ = load_dataset(_collect(tmp_path / "d", 600) and tmp_path / "d")
    for e in data.episodes:
        assert tuple(e["triple"]) not in EVALUATION_TRIPLES
        assert e["task"] not in TASK_IDS
        assert e["layout"] in C.TRAIN_LAYOUTS
        assert e["seed"] < C.TRAIN_SEED_LIMIT
    assert sum(e["expert_steps"] for e in data.episodes) > 0  # expert segments happen
    assert len({int(a) for a in data.actions}) > 30  # and random type-legal actions


def test_resume_after_kill_loses_nothing_and_is_deterministic(tmp_path):
    d = tmp_path / "d"
    m = _collect(d)
    shas = {s["file"]: s["sha256"] for s in m["shards"]}
    # a kill after writing shard 1 but before the manifest update, and shard 2 in flight
    manifest = read_manifest(d)
    manifest["shards"] = manifest["shards"][:1]
    manifest["complete"] = False
    (d / "dataset.json").write_text(json.dumps(manifest))
    (d / m["shards"][2]["file"]).unlink()
    (d / "shard-train-00002.safetensors.tmp123").write_bytes(b"partial")
    m2 = _collect(d)
    assert m2["complete"] and m2["counts"]["transitions"] == 400
    assert {s["file"]: s["sha256"] for s in m2["shards"]} == shas  # same content, same order
    assert not list(d.glob("*.tmp*"))
    # more transitions add shards; the whole old ones stay, the old partial last one is redone
    m3 = _collect(d, 700)
    assert m3["counts"]["transitions"] == 700 and len(m3["shards"]) == 5
    first = sorted(shas)[:2]
    assert {s["file"]: s["sha256"] for s in m3["shards"][:2]} == {f: shas[f] for f in first}


def test_other_configuration_in_same_directory_is_refused(tmp_path):
    _collect(tmp_path / "d")
    with pytest.raises(DatasetError, match="another configuration"):
        _collect(tmp_path / "d", seed=1)


def test_parallel_workers_match_serial(tmp_path):
    a = _collect(tmp_path / "a", 300, workers=1)
    b = _collect(tmp_path / "b", 300, workers=2)
    assert [s["sha256"] for s in a["shards"]] == [s["sha256"] for s in b["shards"]]


def test_eval_split_subsets(tmp_path):
    m = _collect(tmp_path / "e", 300, split="eval", shard_size=100)
    assert set(m["counts"]["subsets"]) == set(C.EVAL_SUBSETS)
    data, _ = load_dataset(tmp_path / "e")
    by = {}
    for e in data.episodes:
        by.setdefault(e["subset"], []).append(e)
    assert all(e["layout"] == C.HELDOUT_LAYOUT for e in by["unseen_layout"])
    assert all(e["task"] in TASK_IDS and e["goal_reached"] for e in by["t1_t5_expert"][:-1])
    assert all(e["seed"] >= C.TRAIN_SEED_LIMIT for e in data.episodes)


def test_physics_source_without_env_is_a_clear_error(tmp_path, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "uamcts.skills.env" else real(name, *a))
    with pytest.raises(DatasetError, match=r"the physics source needs uamcts\.skills\.env \(not available\)"):
        C.collect(tmp_path / "p", 10, source="physics", progress=False)


class _FakeKitchenEnv:
    """The KitchenEnv interface, backed by the symbolic source (stands in for physics)."""

    def __init__(self, layout="galley"):
        from uamcts.models.world_model.sources import SymbolicSource

        self.layout = layout
        self.src = SymbolicSource()

    def reset(self, seed=None, options=None):
        s = self.src.reset(options["task"], self.layout, seed)
        return {"facts": s.facts, "features": s.features}, {"state": s}

    def step(self, action):
        s, outcome, _ = self.src.step(action)
        return {"facts": s.facts, "features": s.features}, 0.0, False, False, {"outcome": outcome, "state": s}


def test_physics_source_through_the_env_interface(tmp_path, monkeypatch):
    mod = types.ModuleType("uamcts.skills.env")
    mod.KitchenEnv = _FakeKitchenEnv
    monkeypatch.setitem(sys.modules, "uamcts.skills.env", mod)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: object() if name == "uamcts.skills.env" else real(name, *a))
    m = C.collect(tmp_path / "p", 120, source="physics", shard_size=60, progress=False)
    assert m["source"] == "physics" and m["counts"]["transitions"] == 120
    phys, _ = load_dataset(tmp_path / "p")
    sym = C.generate(C.Job("train", 0, 60, 0, "symbolic"))
    assert np.array_equal(phys.facts[:60], sym.facts) and np.array_equal(phys.actions[:60], sym.actions)


def test_policy_config_is_validated():
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError):
        C.PolicyConfig(p_expert=1.5)
    with pytest.raises(ConfigError):
        C.PolicyConfig(segment=(5, 2))
