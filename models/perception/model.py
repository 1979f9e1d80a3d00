"""The trained perception network, loaded from its checkpoint, as one call per capture.

``PerceptionModel.load()`` reads the shipped checkpoint (``models/checkpoints/perception_learned``)
or a path, checks its format, vocabulary and checksums, and rebuilds the network.
``perceive(frames, proprio)`` returns, per fact, the probability that it holds and that the
frames show it, and the estimated features.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints" / "perception_learned"


@dataclass
class Percept:
    p_fact: np.ndarray   # float32[NUM_FACTS]: P(fact holds | frames), meaningful where shown
    p_shown: np.ndarray  # float32[NUM_FACTS]: P(the frames show the fact)
    features: np.ndarray  # float32[len(FEATURE_TARGETS)]
    p_seen: np.ndarray | None = None  # float32[ENTITIES]: P(each object and fixture is in view)


class PerceptionModel:
    def __init__(self, net, header: dict, path: Path):
        self.net = net
        self.header = header
        self.path = path
        self.size = int(header["config"]["size"])

    @classmethod
    def load(cls, path=None) -> "PerceptionModel":
        from uamcts.models.perception.network import PerceptionConfig, build_network, load_weights
        from uamcts.models.perception.train import FORMAT, FORMAT_VERSION
        from uamcts.models.safetensors_io import read_checked

        what = "perception checkpoint"
        header, tensors, p = read_checked(path, CHECKPOINT_DIR, what, FORMAT, FORMAT_VERSION)
        net = load_weights(build_network(PerceptionConfig.from_dict(header["config"])), tensors,
                           what, p)
        return cls(net, header, p)

    def perceive_batch(self, head_rgb, head_depth, wrist_rgb, wrist_depth, proprio) -> list[Percept]:
        import torch

        with torch.no_grad():
            f, s, x = self.net(*(torch.from_numpy(np.ascontiguousarray(a)) for a in
                                 (head_rgb, head_depth, wrist_rgb, wrist_depth, proprio)))
            pf, pe = torch.sigmoid(f).numpy(), torch.sigmoid(s).numpy()
            x = x.numpy()
        from uamcts.models.perception.labels import shown_from_entities

        ps = shown_from_entities(pe)
        return [Percept(pf[i], ps[i], x[i], pe[i]) for i in range(len(pf))]

    def perceive(self, frames, proprio: np.ndarray) -> Percept:
        """One capture (:class:`uamcts.sim.cameras.Frames`; a survey capture has no wrist view)."""
        from uamcts.models.perception.collect import view_arrays

        a = view_arrays([frames], self.size)
        return self.perceive_batch(a["head_rgb"], a["head_depth"], a["wrist_rgb"], a["wrist_depth"],
                                   np.asarray(proprio, np.float32)[None])[0]


__all__ = ["CHECKPOINT_DIR", "Percept", "PerceptionModel"]
