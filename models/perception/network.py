"""The perception network: the robot's two RGB-D views and its proprioception to facts.

Each view has its own small convolutional encoder (head and wrist see different things at
different scales); their codes and the proprioception meet in one MLP with three heads:

* ``facts``: a logit per fact, whether it holds (trained only where the frames show it);
* ``seen``: a logit per entity (each object, each fixture), whether it is in view; a fact is
  shown where what it is about is in view (:mod:`.labels`): what the state estimator trusts,
  and what it keeps from memory;
* ``features``: object positions (world frame, metres), door and drawer openings and appliance
  controls (0..1), trained only where the entity is in view.

Inputs are uint8 RGB and uint8 depth (:data:`uamcts.models.perception.collect.DEPTH_SCALE`),
normalised inside the network so that the checkpoint carries its own preprocessing.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from uamcts.domain.state import FEATURE_INDEX
from uamcts.models.perception.labels import ENTITIES
from uamcts.domain.vocabulary import APPLIANCES, NUM_FACTS, OBJECTS, OPENABLES


def feature_targets() -> tuple[str, ...]:
    """The State features the network estimates (the others come from proprioception)."""
    names = [f"{o.name}.{c}" for o in OBJECTS for c in ("x", "y", "z")]
    names += [f"{r.name}.joint" for r in OPENABLES] + [f"{a.name}.control" for a in APPLIANCES]
    return tuple(names)


FEATURE_TARGETS = feature_targets()
FEATURE_TARGET_INDEX = np.array([FEATURE_INDEX[n] for n in FEATURE_TARGETS])


class _Config:
    """to_dict / from_dict of a frozen configuration whose ``channels`` is a tuple."""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @classmethod
    def from_dict(cls, d: dict):
        d = dict(d)
        d["channels"] = tuple(d["channels"])
        return cls(**d)


def load_weights(net, tensors: dict, what: str, path) -> object:
    """``net`` with the checkpoint ``tensors`` loaded, in evaluation mode; a CheckpointError
    naming ``path`` when they do not fit it."""
    import torch

    from uamcts.errors import CheckpointError

    try:
        net.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in tensors.items()})
    except RuntimeError as err:
        raise CheckpointError(f"{what} {path} does not fit its own configuration ({err})") from None
    net.eval()
    return net


@dataclass(frozen=True)
class PerceptionConfig(_Config):
    size: int = 96
    channels: tuple[int, ...] = (24, 32, 48, 64, 96)
    code: int = 192
    hidden: int = 384
    proprio: int = 6


def _encoder(cfg) -> "object":
    """One view's encoder: strided convolutions, then a linear code (``cfg``: either config)."""
    from torch import nn

    layers: list[nn.Module] = []
    c_in = 4
    for k, c in enumerate(cfg.channels):
        layers += [nn.Conv2d(c_in, c, 5 if k == 0 else 3, stride=2, padding=2 if k == 0 else 1),
                   nn.GroupNorm(8, c), nn.ReLU()]
        c_in = c
    side = cfg.size
    for _ in cfg.channels:
        side = (side + 1) // 2
    layers += [nn.Flatten(), nn.Linear(c_in * side * side, cfg.code), nn.ReLU()]
    return nn.Sequential(*layers)


def _view(rgb, depth):
    """uint8 RGB [B, H, W, 3] and uint8 depth [B, H, W] -> float [B, 4, H, W] in -1..1."""
    import torch

    x = torch.cat([rgb.float() / 255.0, depth.float().unsqueeze(-1) / 255.0], dim=-1)
    return (x.permute(0, 3, 1, 2) - 0.5) * 2.0


def build_network(cfg: PerceptionConfig):
    import torch
    from torch import nn

    class PerceptionNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.head = _encoder(cfg)
            self.wrist = _encoder(cfg)
            self.trunk = nn.Sequential(nn.Linear(2 * cfg.code + cfg.proprio, cfg.hidden), nn.ReLU(),
                                       nn.Linear(cfg.hidden, cfg.hidden), nn.ReLU())
            self.facts = nn.Linear(cfg.hidden, NUM_FACTS)
            self.seen = nn.Linear(cfg.hidden, len(ENTITIES))
            self.features = nn.Linear(cfg.hidden, len(FEATURE_TARGETS))

        def code(self, head_rgb, head_depth, wrist_rgb, wrist_depth, proprio):
            """The trunk's output: what the heads read (a backbone for other heads)."""
            h = self.head(_view(head_rgb, head_depth))
            w = self.wrist(_view(wrist_rgb, wrist_depth))
            return self.trunk(torch.cat([h, w, proprio], dim=-1))

        def forward(self, head_rgb, head_depth, wrist_rgb, wrist_depth, proprio):
            z = self.code(head_rgb, head_depth, wrist_rgb, wrist_depth, proprio)
            return self.facts(z), self.seen(z), self.features(z)

    return PerceptionNet()


@dataclass(frozen=True)
class ProgressConfig(_Config):
    """The frame-reading progress scorer: the same two encoders, the instruction's sentence
    embedding, and ``members`` heads whose spread is u_VLM."""

    size: int = 96
    channels: tuple[int, ...] = (16, 24, 32, 48, 64)
    code: int = 128
    hidden: int = 192
    proprio: int = 6
    text: int = 384  # all-MiniLM-L6-v2
    members: int = 5
    #: a perception network's configuration (``PerceptionConfig.to_dict()``) whose trunk is the
    #: frozen backbone: the heads read what it learned to see; None: own encoders
    backbone: dict | None = None


def build_progress_network(cfg: ProgressConfig):
    """Frames + instruction embedding -> ``members`` progress logits [B, K]."""
    import torch
    from torch import nn

    class ProgressNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            if cfg.backbone is not None:
                bcfg = PerceptionConfig.from_dict(cfg.backbone)
                self.backbone = build_network(bcfg)
                self.backbone.requires_grad_(False)
                width = bcfg.hidden + cfg.code + cfg.proprio
            else:
                self.head = _encoder(cfg)
                self.wrist = _encoder(cfg)
                width = 3 * cfg.code + cfg.proprio
            self.text = nn.Sequential(nn.Linear(cfg.text, cfg.code), nn.ReLU())
            self.members = nn.ModuleList(
                nn.Sequential(nn.Linear(width, cfg.hidden), nn.ReLU(), nn.Linear(cfg.hidden, 1))
                for _ in range(cfg.members))

        def forward(self, head_rgb, head_depth, wrist_rgb, wrist_depth, proprio, text):
            if cfg.backbone is not None:
                with torch.no_grad():
                    seen = self.backbone.code(head_rgb, head_depth, wrist_rgb, wrist_depth, proprio)
                z = torch.cat([seen, self.text(text), proprio], dim=-1)
            else:
                h = self.head(_view(head_rgb, head_depth))
                w = self.wrist(_view(wrist_rgb, wrist_depth))
                z = torch.cat([h, w, self.text(text), proprio], dim=-1)
            return torch.cat([m(z) for m in self.members], dim=-1)

    return ProgressNet()


__all__ = ["FEATURE_TARGETS", "FEATURE_TARGET_INDEX", "PerceptionConfig", "ProgressConfig",
           "build_network", "build_progress_network", "load_weights"]
