"""Shards and manifests: round trips, damaged files and foreign vocabularies are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import DatasetError
from uamcts.models.world_model.dataset import (
    Transitions,
    load_dataset,
    read_shard,
    violation_code,
    violation_of,
    write_shard,
)
from uamcts.domain.outcome import Violation


def test_shard_roundtrip(tiny_data, tmp_path):
    part = tiny_data.subset(np.arange(500))
    write_shard(tmp_path / "s.safetensors", part, {"key": "train:0"})
    back = read_shard(tmp_path / "s.safetensors")
    for name in ("facts", "features", "actions", "next_facts", "next_features", "success", "violation",
                 "episode", "step"):
        assert np.array_equal(getattr(back, name), getattr(part, name)), name
    assert [e["id"] for e in back.episodes] == [e["id"] for e in part.episodes]


def test_transition_keeps_state_action_next_state_outcome(tiny_data):
    t = tiny_data
    assert t.facts.shape == t.next_facts.shape and t.features.shape == t.next_features.shape
    assert set(np.unique(t.violation)) <= {0, violation_code(Violation.PRECONDITION)}
    assert ((t.violation == 0) == t.success).all()
    assert violation_of(violation_code(Violation.DROP)) is Violation.DROP and violation_of(0) is None
    # a failed symbolic primitive leaves the facts unchanged
    assert (t.facts[~t.success] == t.next_facts[~t.success]).all()


def test_damaged_shard_is_refused(tiny_data, tmp_path):
    p = tmp_path / "s.safetensors"
    write_shard(p, tiny_data.subset(np.arange(50)), {"key": "train:0"})
    p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(DatasetError, match="damaged"):
        read_shard(p)


def test_missing_and_foreign_datasets_are_refused(tmp_path):
    with pytest.raises(DatasetError, match="not a world-model dataset"):
        load_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps(
        {"kind": "uamcts-wm-transitions", "schema_version": 1, "vocabulary_hash": "0000", "shards": []}))
    with pytest.raises(DatasetError, match="vocabulary"):
        load_dataset(tmp_path)


def test_episode_slices_are_in_step_order(tiny_data):
    for rows in tiny_data.episode_slices()[:20]:
        assert (np.diff(tiny_data.step[rows]) == 1).all()
        # consecutive transitions chain: next state of step t is the state of step t + 1
        assert (tiny_data.next_facts[rows[:-1]] == tiny_data.facts[rows[1:]]).all()
        assert np.allclose(tiny_data.next_features[rows[:-1]], tiny_data.features[rows[1:]])


def test_concatenate_empty():
    assert len(Transitions.concatenate([])) == 0
