"""The perception network's checkpoint: trained on a few synthetic shards, written, checked and
loaded back; damage and a wrong vocabulary are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import CheckpointError
from uamcts.models.perception.labels import ENTITIES
from uamcts.models.perception.model import PerceptionModel
from uamcts.models.perception.network import FEATURE_TARGETS, PerceptionConfig
from uamcts.models.perception.train import TrainSettings, train
from uamcts.domain.state import NUM_FEATURES
from uamcts.domain.vocabulary import FACT_INDEX, NUM_FACTS

TINY = PerceptionConfig(size=16, channels=(8, 8), code=16, hidden=32)


def _shard(path, seed: int, n: int = 12) -> None:
    rng = np.random.default_rng(seed)
    facts = np.zeros((n, NUM_FACTS), dtype=bool)
    facts[:, FACT_INDEX["in(mug,cabinet)"]] = True
    facts[n // 2:, FACT_INDEX["open(cabinet)"]] = True
    counts = np.zeros((n, 2, len(ENTITIES)), dtype=np.int32)
    counts[:, 0, :] = 50
    np.savez_compressed(
        path / f"galley_Panda_T1_{seed}.npz",
        head_rgb=rng.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8),
        head_depth=rng.integers(0, 255, (n, 16, 16), dtype=np.uint8),
        wrist_rgb=rng.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8),
        wrist_depth=rng.integers(0, 255, (n, 16, 16), dtype=np.uint8),
        counts=counts, facts=facts, features=np.zeros((n, NUM_FEATURES), np.float32),
        proprio=np.zeros((n, 6), np.float32), step=np.arange(n))


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    data = tmp_path_factory.mktemp("frames")
    for seed in (1, 2, 3):
        _shard(data, seed)
    out = tmp_path_factory.mktemp("ckpt")
    metrics = train(data, out, val_seeds={3}, cfg=TINY,
                    settings=TrainSettings(epochs=2, batch_size=8, threads=1), progress=False)
    return out, metrics


def test_training_writes_a_checkpoint_with_its_figures_and_priors(checkpoint):
    out, metrics = checkpoint
    assert (out / "model.safetensors").is_file()
    assert metrics["validation"]["samples"] == 12 and metrics["train"]["samples"] == 24
    header = json.loads((out / "config.json").read_text())
    assert header["priors"]["location"]["mug"] == {"in(mug,cabinet)": 1.0}
    assert header["dataset"] == {"train_episodes": 2, "validation_episodes": 1, "layouts": ["galley"]}


def test_the_checkpoint_loads_and_perceives(checkpoint):
    out, _ = checkpoint
    m = PerceptionModel.load(out)
    assert m.size == 16
    (p,) = m.perceive_batch(np.zeros((1, 16, 16, 3), np.uint8), np.zeros((1, 16, 16), np.uint8),
                            np.zeros((1, 16, 16, 3), np.uint8), np.zeros((1, 16, 16), np.uint8),
                            np.zeros((1, 6), np.float32))
    assert p.p_fact.shape == p.p_shown.shape == (NUM_FACTS,)
    assert p.features.shape == (len(FEATURE_TARGETS),)
    assert ((0 <= p.p_fact) & (p.p_fact <= 1)).all()


def test_a_damaged_or_foreign_checkpoint_is_refused(checkpoint, tmp_path):
    from uamcts.models.safetensors_io import read_checkpoint_file, write_checkpoint_file

    out, _ = checkpoint
    header, tensors = read_checkpoint_file(out / "model.safetensors", "x")
    bad = dict(header, vocabulary_hash="0" * 12)
    write_checkpoint_file(tmp_path / "vocab", tensors, bad)
    with pytest.raises(CheckpointError, match="vocabulary"):
        PerceptionModel.load(tmp_path / "vocab")
    write_checkpoint_file(tmp_path / "other", tensors, dict(header, format="something-else"))
    with pytest.raises(CheckpointError, match="not a uamcts perception checkpoint"):
        PerceptionModel.load(tmp_path / "other")
    with pytest.raises(CheckpointError, match="does not exist"):
        PerceptionModel.load(tmp_path / "missing")
    raw = (out / "model.safetensors").read_bytes()
    (tmp_path / "flip").mkdir()
    flipped = bytearray(raw)
    flipped[-5] ^= 0xFF  # a tensor byte
    (tmp_path / "flip" / "model.safetensors").write_bytes(bytes(flipped))
    with pytest.raises(CheckpointError, match="checksum"):
        PerceptionModel.load(tmp_path / "flip")
