"""Fixtures of the world-model tests: tiny symbolic datasets and a tiny trained checkpoint."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="session")
def tiny_data():
    """3000 training transitions of the symbolic source (the exploration policy)."""
    from uamcts.models.world_model.collect import Job, generate

    return generate(Job("train", 0, 3000, 0, "symbolic"))


@pytest.fixture(scope="session")
def tiny_eval():
    from uamcts.models.world_model.heldout import eval_sets

    return eval_sets("symbolic", transitions=300, seed=0)


@pytest.fixture(scope="session")
def tiny_ckpt(tiny_data, tmp_path_factory):
    """A 3-member, 32-unit ensemble trained a few hundred steps on ``tiny_data``; its directory."""
    from uamcts.models.world_model.network import WMConfig
    from uamcts.models.world_model.train import TrainConfig, train

    out = tmp_path_factory.mktemp("wm") / "tiny"
    metrics = train(tiny_data, out, config=WMConfig(members=3, hidden=(32, 32)),
                    train_config=TrainConfig(epochs=15, batch_size=128, eval_every=100, time_budget_s=120,
                                             threads=1),
                    progress=False, command="test")
    assert (out / "model.safetensors").is_file()
    return out, metrics


@pytest.fixture()
def rng():
    return np.random.default_rng(0)
