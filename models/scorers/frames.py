"""``frames``: progress read from the robot's camera frames and the instruction (a VLM trained here).

The network (:func:`uamcts.models.perception.network.build_progress_network`) reads the head and
wrist RGB-D views, the odometry, and the instruction through all-MiniLM-L6-v2; ``members`` heads
trained on bootstrap draws give Phi (their mean) and u_VLM (their variance). It never reads the
facts or the goal.

Each observation must carry its frames (``Observation.frames``). In the agent
(:class:`uamcts.agent.bindings.FrameSource`) the observed state is shown the real frames of the
robot's cameras; a state the world model only imagined is written into a scratch kitchen and
rendered by the same cameras, arm in its home posture. Trained by
:mod:`uamcts.models.scorers.frames_train`; the shipped checkpoint is
``models/checkpoints/scorer_frames``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from uamcts.errors import BackendError
from uamcts.models.observation import Observation
from uamcts.models.scorers.base import ScorerBackend, members_phi_u

CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints" / "scorer_frames"


def load_frames_checkpoint(path=None):
    """``(net, header, file)`` of a frame-scorer checkpoint (the shipped one when None)."""
    from uamcts.models.perception.network import (ProgressConfig, build_progress_network,
                                                  load_weights)
    from uamcts.models.safetensors_io import read_checked
    from uamcts.models.scorers.frames_train import FORMAT, FORMAT_VERSION

    what = "frame-scorer checkpoint"
    header, tensors, p = read_checked(path, CHECKPOINT_DIR, what, FORMAT, FORMAT_VERSION)
    net = load_weights(build_progress_network(ProgressConfig.from_dict(header["config"])), tensors,
                       what, p)
    return net, header, p


class FramesScorer(ScorerBackend):
    """See the module docstring. Option: ``checkpoint`` (a directory or file)."""

    name = "frames"
    privileged = False
    accepts_frames = True

    def __init__(self, *, checkpoint=None, **kw: Any):
        super().__init__(**kw)
        self.net, self.header, self.path = load_frames_checkpoint(checkpoint)
        self.size = int(self.header["config"]["size"])
        self._digest = str(self.header.get("tensors_sha256", ""))[:16]
        self._embedder = None

    def embed(self, texts: list[str]) -> np.ndarray:
        if self._embedder is None:
            from uamcts.models.priors.embedding import shared_embedder

            self._embedder = shared_embedder()
        return self._embedder.encode(list(texts))

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        from uamcts.models.perception.collect import proprio_vector, view_arrays
        from uamcts.models.scorers.frames_train import predict_members

        if any(o.frames is None for o in observations):
            raise BackendError("an observation without camera frames (the frames scorer reads "
                               "the robot's cameras)")
        arrays = view_arrays([o.frames for o in observations], self.size)
        arrays["proprio"] = np.stack([proprio_vector(o.state) for o in observations])
        arrays["text"] = np.repeat(self.embed([instruction]), len(observations), axis=0)
        return members_phi_u(predict_members(self.net, arrays), self.uncertainty)

    def _cache_extra(self) -> str:
        return f"{self.name}|{self.uncertainty}|{self._digest}"

    def info(self) -> dict[str, Any]:
        return {**super().info(), "checkpoint": str(self.path),
                "members": int(self.header["config"]["members"]),
                "inputs": "head and wrist RGB-D frames, odometry and the instruction's MiniLM "
                          "embedding; never the facts or the goal"}


__all__ = ["FramesScorer", "load_frames_checkpoint"]
