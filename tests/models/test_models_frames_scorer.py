"""The frames scorer: trained on a few synthetic shards, loaded, scoring observations with frames,
and a counted fallback (never a crash) for an observation without them."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import CheckpointError
from uamcts.models.observation import Observation, observation_key
from uamcts.models.perception.network import ProgressConfig
from uamcts.models.scorers.frames import FramesScorer
from uamcts.models.scorers.frames_train import FramesTrainSettings, shard_task, train
from uamcts.sim.cameras import Frames
from uamcts.domain.state import State

TINY = ProgressConfig(size=16, channels=(8, 8), code=16, hidden=16, text=8, members=3)


def fake_embed(texts):
    return np.stack([np.full(8, (len(t) % 7) / 7.0, dtype=np.float32) for t in texts])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "perception"))
    from test_perception_model import _shard

    data = tmp_path_factory.mktemp("frames")
    for seed in (1, 2):
        _shard(data, seed)
    out = tmp_path_factory.mktemp("fs")
    m = train(data, out, val_seeds={2}, cfg=TINY, embed=fake_embed, progress=False,
              settings=FramesTrainSettings(epochs=1, batch_size=4, threads=1))
    return out, m


def test_shard_names_are_read_from_the_right():
    assert shard_task("l_shape_Panda_family:12_200") == ("l_shape", "family:12", 200)
    assert shard_task("galley_UR5e_T3_7") == ("galley", "T3", 7)


def test_training_and_scoring(checkpoint):
    out, metrics = checkpoint
    assert metrics["validation"]["frames"] > 0 and metrics["train_frames"] > 0
    s = FramesScorer(checkpoint=out)
    s.embed = fake_embed
    frames = Frames({"head": np.zeros((16, 16, 3), np.uint8), "wrist": np.zeros((16, 16, 3), np.uint8)},
                    {"head": np.ones((16, 16), np.float32), "wrist": np.ones((16, 16), np.float32)})
    st = State.from_facts(["at(sink)"])
    phi, u = s.score([Observation(st, frames=frames, frames_id="live:1")], "Put the mug away.")
    assert 0.0 <= phi[0] <= 1.0 and u[0] >= 0.0
    assert s.usage()["fallbacks"] == 0
    # a real capture and a rendering of the same facts are cached apart
    assert (observation_key(Observation(st, frames_id="live:1"))
            != observation_key(Observation(st, frames_id="imagined")))
    phi, u = s.score([Observation(State.from_facts(["at(fridge)"]))], "Put the mug away.")
    assert phi[0] == s.fallback_phi and s.usage()["fallbacks"] == 1


def test_a_foreign_checkpoint_is_refused(tmp_path, checkpoint):
    from uamcts.models.safetensors_io import read_checkpoint_file, write_checkpoint_file

    out, _ = checkpoint
    header, tensors = read_checkpoint_file(out / "model.safetensors", "x")
    write_checkpoint_file(tmp_path / "p", tensors, dict(header, format="uamcts-perception"))
    with pytest.raises(CheckpointError, match="not a uamcts frame-scorer checkpoint"):
        FramesScorer(checkpoint=tmp_path / "p")


def test_heads_on_a_frozen_perception_backbone(tmp_path_factory):
    """The scorer's heads can read a perception network's trunk, which stays as it was trained."""
    import sys
    from pathlib import Path

    import torch

    sys.path.insert(0, str(Path(__file__).parent / "perception"))
    from test_perception_model import TINY as TINY_PERCEPTION, _shard

    from uamcts.models.perception.model import PerceptionModel
    from uamcts.models.perception.train import TrainSettings
    from uamcts.models.perception.train import train as train_perception

    data = tmp_path_factory.mktemp("frames_b")
    for seed in (1, 2):
        _shard(data, seed)
    pdir = tmp_path_factory.mktemp("perc")
    train_perception(data, pdir, {2}, cfg=TINY_PERCEPTION, progress=False,
                     settings=TrainSettings(epochs=1, batch_size=8, threads=1))
    out = tmp_path_factory.mktemp("fs_b")
    train(data, out, val_seeds={2}, cfg=TINY, embed=fake_embed, progress=False, backbone=pdir,
          settings=FramesTrainSettings(epochs=1, batch_size=4, threads=1))
    s = FramesScorer(checkpoint=out)
    before = PerceptionModel.load(pdir).net.state_dict()
    after = s.net.backbone.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)
