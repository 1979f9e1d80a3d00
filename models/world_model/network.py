"""The ensemble network (torch, for training) and its configuration.

K members (default 5), each with its own weights, initialised independently and trained on its own
bootstrap resample of the data; all members run as one batched matrix product (``torch.baddbmm``
over a leading member dimension).

A member has two towers (MLPs with ReLU): the DISCRETE tower reads the fact vector (0/1) and the
one-hot action (and the features when ``features_to_facts``) and predicts the next facts and
p_success; the FEATURE tower reads the facts, the features standardised with the training set's
mean and standard deviation, and the one-hot action, and predicts the feature deltas. Keeping the
features out of the fact heads by default makes the open loop robust: the model's own predicted
features (imperfect) are its next input, and facts predicted from facts alone cannot be led astray
by them (measured in docs/world_model.md). Outputs:

* one categorical head per exclusive fact group (``at``, ``holding``, the location of each
  object; see :mod:`.structure`) and one Bernoulli head per remaining fact; with
  ``residual=True`` the logits get ``+ gain * onehot(current class)`` (categorical) and
  ``+ gain * (2 x - 1)`` (Bernoulli) with a learned per-member gain, so that "nothing changes"
  is the default the network has to argue against: it effectively predicts fact FLIPS;
* the logit of p_success;
* the mean and log-variance of the standardised feature deltas (a Gaussian, as in PETS; the
  log-variance is softly bounded between learned limits).

With ``heads="bernoulli"`` every fact is an independent Bernoulli head (the plain baseline).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from uamcts.errors import ConfigError
from uamcts.domain.state import NUM_FEATURES
from uamcts.domain.vocabulary import NUM_ACTIONS, NUM_FACTS

from .structure import NEG, FactStructure, build_structure

HEADS = ("structured", "bernoulli")


@dataclass(frozen=True)
class WMConfig:
    members: int = 5
    hidden: tuple[int, ...] = (128, 128)  # the discrete tower (facts and p_success)
    feature_hidden: tuple[int, ...] = (64, 64)  # the feature tower (feature deltas)
    features_to_facts: bool = False  # whether the discrete tower also reads the features
    heads: str = "structured"
    residual: bool = True
    residual_init: float = 3.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "feature_hidden", tuple(int(h) for h in self.feature_hidden))
        if self.members < 1:
            raise ConfigError(f"members must be >= 1, got {self.members}")
        for h in (self.hidden, self.feature_hidden):
            if not h or min(h) < 1:
                raise ConfigError(f"hidden sizes must be >= 1, got {h}")
        if self.heads not in HEADS:
            from uamcts.errors import UnknownNameError

            raise UnknownNameError("world-model heads", self.heads, HEADS)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        d["feature_hidden"] = list(self.feature_hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "WMConfig":
        names = {f.name for f in fields(cls)}
        return cls(**{k: (tuple(v) if k in ("hidden", "feature_hidden") else v) for k, v in d.items()
                      if k in names})


def structure_for(cfg: WMConfig) -> FactStructure:
    return build_structure(categorical=cfg.heads == "structured")


@dataclass
class Layout:
    """Offsets of the heads in the output vector."""

    G: int
    W: int
    Nb: int
    D: int = NUM_FEATURES

    @property
    def cat(self) -> slice:
        return slice(0, self.G * self.W)

    @property
    def bits(self) -> slice:
        s = self.G * self.W
        return slice(s, s + self.Nb)

    @property
    def success(self) -> int:
        return self.G * self.W + self.Nb

    @property
    def mean(self) -> slice:
        s = self.success + 1
        return slice(s, s + self.D)

    @property
    def logvar(self) -> slice:
        s = self.success + 1 + self.D
        return slice(s, s + self.D)

    @property
    def size(self) -> int:
        return self.success + 1 + 2 * self.D

    @property
    def discrete_size(self) -> int:
        """Outputs of the discrete tower: cat | bits | success."""
        return self.success + 1


def output_layout(structure: FactStructure) -> Layout:
    return Layout(structure.num_groups, structure.width, structure.num_bits)


INPUT_DIM = NUM_FACTS + NUM_FEATURES + NUM_ACTIONS


def tower_dims(cfg: "WMConfig", out: "Layout") -> dict[str, list[int]]:
    """Layer widths of the two towers: ``weights.i`` (discrete) and ``fweights.i`` (features)."""
    d_in = INPUT_DIM if cfg.features_to_facts else NUM_FACTS + NUM_ACTIONS
    return {"": [d_in, *cfg.hidden, out.discrete_size], "f": [INPUT_DIM, *cfg.feature_hidden, 2 * out.D]}


@dataclass
class Normaliser:
    """Standardisation of input features and feature-delta targets (stored in the checkpoint)."""

    feat_mean: np.ndarray
    feat_std: np.ndarray
    delta_mean: np.ndarray
    delta_std: np.ndarray

    @classmethod
    def fit(cls, features: np.ndarray, next_features: np.ndarray) -> "Normaliser":
        f = features.astype(np.float64)
        d = next_features.astype(np.float64) - f
        fs, ds = f.std(0), d.std(0)
        return cls(f.mean(0).astype(np.float32), np.where(fs > 1e-6, fs, 1.0).astype(np.float32),
                   d.mean(0).astype(np.float32), np.where(ds > 1e-6, ds, 1.0).astype(np.float32))

    def to_dict(self) -> dict:
        return {k: [float(x) for x in getattr(self, k)] for k in ("feat_mean", "feat_std", "delta_mean", "delta_std")}

    @classmethod
    def from_dict(cls, d: dict) -> "Normaliser":
        arrs = {k: np.asarray(d[k], dtype=np.float32) for k in ("feat_mean", "feat_std", "delta_mean", "delta_std")}
        for k, v in arrs.items():
            if v.shape != (NUM_FEATURES,) or not np.isfinite(v).all():
                raise ValueError(f"normalisation {k} has shape {v.shape} or non-finite values")
            if k.endswith("_std") and not (v > 0).all():
                # a zero std divides the features by zero: NaN p_success on every state
                bad = int(np.flatnonzero(~(v > 0))[0])
                raise ValueError(f"normalisation {k}[{bad}] is {float(v[bad])!r}; a standard deviation must be > 0")
        return cls(**arrs)


def _torch():
    import torch

    return torch


def build_network(cfg: WMConfig):
    """The torch ensemble for ``cfg`` (imported lazily: inference does not need torch)."""
    torch = _torch()
    nn = torch.nn

    class EnsembleNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.cfg = cfg
            self.structure = structure_for(cfg)
            self.out = output_layout(self.structure)
            K = cfg.members
            self.dims = tower_dims(cfg, self.out)
            for prefix, dims in self.dims.items():
                ws, bs = nn.ParameterList(), nn.ParameterList()
                for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
                    w = torch.empty(K, a, b)
                    last = i == len(dims) - 2
                    bound = 0.5 / math.sqrt(a) if last else math.sqrt(6.0 / a)  # He-uniform for ReLU
                    for k in range(K):  # independent initialisation of every member
                        g = torch.Generator().manual_seed(cfg.seed * 1000 + k * 31 + i + (500 if prefix else 0))
                        w[k] = (torch.rand(a, b, generator=g) * 2 - 1) * bound
                    ws.append(nn.Parameter(w))
                    bs.append(nn.Parameter(torch.zeros(K, 1, b)))
                setattr(self, prefix + "weights", ws)
                setattr(self, prefix + "biases", bs)
            G, W, Nb = self.out.G, self.out.W, self.out.Nb
            init = cfg.residual_init if cfg.residual else 0.0
            self.gain_cat = nn.Parameter(torch.full((K, 1, 1), init), requires_grad=cfg.residual)
            self.gain_bit = nn.Parameter(torch.full((K, 1, 1), init), requires_grad=cfg.residual)
            self.max_logvar = nn.Parameter(torch.full((1, 1, NUM_FEATURES), 1.0))
            self.min_logvar = nn.Parameter(torch.full((1, 1, NUM_FEATURES), -8.0))
            self.register_buffer("mask", torch.as_tensor(np.where(self.structure.valid, 0.0, NEG),
                                                         dtype=torch.float32).reshape(1, 1, G, W))

        def forward(self, x, cur_onehot, cur_bits):
            """x [K, B, in]; cur_onehot [K, B, G, W] (or [B, G, W]); cur_bits [K, B, Nb] -> dict."""
            F, D = NUM_FACTS, NUM_FEATURES
            xd = x if self.cfg.features_to_facts else torch.cat([x[..., :F], x[..., F + D:]], dim=-1)
            h = self._mlp(xd, self.weights, self.biases)
            hf = self._mlp(x, self.fweights, self.fbiases)
            o = self.out
            K, B = h.shape[0], h.shape[1]
            cat = h[..., o.cat].reshape(K, B, o.G, o.W) + self.mask
            bits = h[..., o.bits]
            if self.cfg.residual:
                cat = cat + self.gain_cat.unsqueeze(-1) * cur_onehot
                bits = bits + self.gain_bit * (2 * cur_bits - 1)
            logvar = hf[..., o.D:]
            logvar = self.max_logvar - torch.nn.functional.softplus(self.max_logvar - logvar)
            logvar = self.min_logvar + torch.nn.functional.softplus(logvar - self.min_logvar)
            return {"cat": cat, "bits": bits, "success": h[..., o.success], "mean": hf[..., :o.D],
                    "logvar": logvar}

        @staticmethod
        def _mlp(h, weights, biases):
            n = len(weights)
            for i, (w, b) in enumerate(zip(weights, biases)):
                h = torch.baddbmm(b, h, w)
                if i < n - 1:
                    h = torch.relu(h)
            return h

    return EnsembleNet()


__all__ = ["HEADS", "INPUT_DIM", "tower_dims", "Layout", "Normaliser", "WMConfig", "build_network", "output_layout",
           "structure_for"]
