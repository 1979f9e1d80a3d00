"""Networks, training and checkpoints of the learned progress scorer and the learned action prior.

Inference is numpy only (no torch import at planning time); training uses torch on the CPU.

**Scorer network**: an ensemble of ``members`` MLPs, state inputs -> hidden -> hidden -> 1,
sigmoid: phi = mean over members, u_VLM = variance over members (the ensemble's disagreement).
Each member trains on its own bootstrap weights (Poisson(1) per example) and initialisation.

**Prior network** (per member): the state inputs -> ``hidden`` (ReLU) = h; per action,
relu(h W_h + x_a W_a + b) -> ``hidden`` -> 1 logit, x_a the action inputs of
:func:`~uamcts.models.learned.features.action_inputs`; P(a) = softmax over the actions,
averaged over members. Trained by cross-entropy on the expert's next action.

**Checkpoint**: one safetensors file (``model.safetensors``; a path may name it or its directory)
whose metadata key ``uamcts`` holds a JSON header::

    format            "uamcts-learned-model"
    format_version    1
    kind              "scorer" or "prior"
    vocabulary_hash   uamcts.domain.vocabulary.vocabulary_hash() at training time
    config            the network configuration (LearnedConfig)
    training          provenance: dataset counts, command, time, final losses
    tensors_sha256    sha256 over every tensor's name, dtype, shape and bytes, in name order
    header_sha256     sha256 over the canonical JSON of all the above (the config included): see
                      :mod:`uamcts.models.safetensors_io`

Loading refuses (:class:`~uamcts.errors.CheckpointError`, naming the file and the reason) a
missing file, a file that is not safetensors, a missing or non-JSON header, another format,
kind or version, another scene vocabulary, a tensor or header checksum mismatch (a flipped byte
in the data, a changed digit in the header), NaN or infinite tensor values and tensor shapes
that do not fit the config. No pickle anywhere.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from uamcts.errors import CheckpointError
from uamcts.models.safetensors_io import MODEL_FILE, verify_checksums, write_checkpoint_file
from uamcts.domain.vocabulary import vocabulary_hash

FORMAT = "uamcts-learned-model"
FORMAT_VERSION = 1
CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
KINDS = ("scorer", "prior")


@dataclass(frozen=True)
class LearnedConfig:
    kind: str = "scorer"
    members: int = 5
    hidden: int = 64
    raw_facts: bool = False
    action_onehot: bool = True
    text_embedding: int = 0  # 0: no MiniLM input; else the projected width (reserved)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "LearnedConfig":
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        return cls(**known)


@dataclass
class LearnedCheckpoint:
    config: LearnedConfig
    tensors: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)
    path: Path | None = None


# -- shapes ------------------------------------------------------------------------------------
def tensor_shapes(cfg: LearnedConfig) -> dict[str, tuple[int, ...]]:
    from uamcts.models.learned.features import ACTION_DIM, state_dim

    K, H, D = cfg.members, cfg.hidden, state_dim(cfg.raw_facts)
    if cfg.kind == "scorer":
        return {"w0": (K, D, H), "b0": (K, 1, H), "w1": (K, H, H), "b1": (K, 1, H), "w2": (K, H, 1), "b2": (K, 1, 1)}
    return {"ws": (K, D, H), "bs": (K, 1, H), "wh": (K, H, H), "wa": (K, ACTION_DIM, H), "bj": (K, 1, H),
            "w1": (K, H, H), "b1": (K, 1, H), "wo": (K, H, 1), "bo": (K, 1, 1)}


# -- numpy inference ---------------------------------------------------------------------------
def _relu(x):
    return np.maximum(x, 0.0)


def scorer_forward(t: dict[str, np.ndarray], X: np.ndarray) -> np.ndarray:
    """float64[K, B]: each member's phi for inputs X [B, D]."""
    h = _relu(np.einsum("bd,kdh->kbh", X, t["w0"]) + t["b0"])
    h = _relu(np.einsum("kbh,khg->kbg", h, t["w1"]) + t["b1"])
    z = (np.einsum("kbh,kho->kbo", h, t["w2"]) + t["b2"])[..., 0]
    return 1.0 / (1.0 + np.exp(-z.astype(np.float64)))


def prior_forward(t: dict[str, np.ndarray], X: np.ndarray, A: np.ndarray) -> np.ndarray:
    """float64[K, B, NA]: each member's logits; X [B, D], A [B, NA, DA]."""
    hs = _relu(np.einsum("bd,kdh->kbh", X, t["ws"]) + t["bs"])  # [K, B, H]
    j = np.einsum("kbh,khg->kbg", hs, t["wh"])[:, :, None, :] + np.einsum("bad,kdg->kbag", A, t["wa"])
    j = _relu(j + t["bj"][:, :, None, :])
    j = _relu(np.einsum("kbag,kgh->kbah", j, t["w1"]) + t["b1"][:, :, None, :])
    return (np.einsum("kbah,kho->kbao", j, t["wo"]) + t["bo"][:, :, None, :])[..., 0].astype(np.float64)


# -- checkpoints -------------------------------------------------------------------------------
def resolve_path(path) -> Path:
    p = Path(path)
    return p / MODEL_FILE if p.is_dir() or p.suffix != ".safetensors" else p


def save_checkpoint(path, ckpt: LearnedCheckpoint, *, vocab_hash: str | None = None) -> Path:
    """Write atomically to ``path`` (a ``.safetensors`` file or a directory)."""
    header = {**ckpt.meta, "format": FORMAT, "format_version": FORMAT_VERSION,
              "kind": ckpt.config.kind, "vocabulary_hash": vocab_hash or vocabulary_hash(),
              "config": ckpt.config.to_dict()}
    return write_checkpoint_file(path, ckpt.tensors, header)


def default_checkpoint(kind: str) -> Path:
    return CHECKPOINT_DIR / f"{kind}_learned" / MODEL_FILE


def load_checkpoint(path=None, kind: str = "scorer") -> LearnedCheckpoint:
    """Load and check a learned-model checkpoint (the shipped one of ``kind`` when path is None)."""
    from uamcts.models.safetensors_io import read_checkpoint_file

    what = f"learned {kind} checkpoint"
    p = default_checkpoint(kind) if path is None else resolve_path(path)
    header, tensors = read_checkpoint_file(p, what)
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{p} is not a uamcts learned-model checkpoint")
    if int(header.get("format_version", -1)) != FORMAT_VERSION:
        raise CheckpointError(f"{what} {p} has format version {header.get('format_version')}, "
                              f"this uamcts reads {FORMAT_VERSION}")
    if header.get("kind") != kind:
        raise CheckpointError(f"{p} is a learned {header.get('kind')} checkpoint, not a {kind} one")
    if header.get("vocabulary_hash") != vocabulary_hash():
        raise CheckpointError(
            f"{what} {p} was trained for scene vocabulary {header.get('vocabulary_hash')}, but this scene's "
            f"vocabulary is {vocabulary_hash()}; retrain it (uamcts train-scorer)")
    verify_checksums(p, what, header, tensors)
    try:
        cfg = LearnedConfig.from_dict(header["config"])
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"{what} {p} is damaged: bad config ({err})") from None
    for name, shape in tensor_shapes(cfg).items():
        if name not in tensors:
            raise CheckpointError(f"{what} {p} is damaged: tensor {name} is missing")
        if tuple(tensors[name].shape) != shape:
            raise CheckpointError(f"{what} {p} is damaged: tensor {name} has shape {tuple(tensors[name].shape)}, "
                                  f"the config needs {shape}")
    meta = {k: v for k, v in header.items() if k != "config"}
    return LearnedCheckpoint(cfg, {k: v.astype(np.float32) for k, v in tensors.items()}, meta, p)


# -- inputs of a dataset -----------------------------------------------------------------------
def _inputs(facts, task_of, instructions, cfg: LearnedConfig, actions: bool = False):
    from uamcts.models.learned.features import action_inputs, state_dim, state_inputs
    from uamcts.models.scorers.task_text import parse_instruction

    X = np.zeros((len(facts), state_dim(cfg.raw_facts)), np.float32)
    A = None
    for ti in np.unique(task_of):
        idx = np.flatnonzero(task_of == ti)
        spec = parse_instruction(instructions[int(ti)])
        X[idx] = state_inputs(facts[idx], spec, raw_facts=cfg.raw_facts)
        if actions:
            a = action_inputs(facts[idx], spec, action_onehot=cfg.action_onehot)
            if A is None:
                A = np.zeros((len(facts),) + a.shape[1:], np.float32)
            A[idx] = a
    return X, A


# -- training ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainSettings:
    epochs: int = 40
    batch_size: int = 256
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1
    time_budget_s: float = 240.0
    val_fraction: float = 0.15  # of the triples, held out for validation


def _split(groups: np.ndarray, frac: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    ug = np.unique(groups)
    rng = np.random.default_rng(seed + 7)
    n_val = int(round(frac * len(ug))) if frac > 0 else 0
    val_g = set(rng.permutation(ug)[:n_val].tolist())
    is_val = np.array([g in val_g for g in groups], dtype=bool)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def _init(shapes: dict, gen) -> dict:
    import torch

    params = {}
    for name, shape in shapes.items():
        if name.startswith("b"):
            params[name] = torch.zeros(shape)
        else:
            fan_in = shape[1]
            params[name] = torch.randn(shape, generator=gen) * (2.0 / fan_in) ** 0.5
        params[name].requires_grad_(True)
    return params


def _t_scorer(p, X):
    import torch

    h = torch.relu(torch.einsum("bd,kdh->kbh", X, p["w0"]) + p["b0"])
    h = torch.relu(torch.einsum("kbh,khg->kbg", h, p["w1"]) + p["b1"])
    return (torch.einsum("kbh,kho->kbo", h, p["w2"]) + p["b2"])[..., 0]  # logits [K, B]


def _t_prior(p, X, A):
    import torch

    hs = torch.relu(torch.einsum("bd,kdh->kbh", X, p["ws"]) + p["bs"])
    j = torch.einsum("kbh,khg->kbg", hs, p["wh"])[:, :, None, :] + torch.einsum("bad,kdg->kbag", A, p["wa"])
    j = torch.relu(j + p["bj"][:, :, None, :])
    j = torch.relu(torch.einsum("kbag,kgh->kbah", j, p["w1"]) + p["b1"][:, :, None, :])
    return (torch.einsum("kbah,kho->kbao", j, p["wo"]) + p["bo"][:, :, None, :])[..., 0]  # [K, B, NA]


def train_model(data, cfg: LearnedConfig, ts: TrainSettings = TrainSettings(), *, progress: bool = False,
                log=None) -> tuple[LearnedCheckpoint, dict]:
    """Train a scorer or prior (``cfg.kind``) on a :class:`~uamcts.models.learned.data.Dataset`."""
    import torch

    torch.set_num_threads(max(1, ts.threads))
    gen = torch.Generator().manual_seed(ts.seed)
    rng = np.random.default_rng(ts.seed)
    t0 = time.perf_counter()
    if cfg.kind == "scorer":
        X, _ = _inputs(data.facts, data.task_of, data.instructions, cfg)
        y = data.progress.astype(np.float32)
        groups = data.group
        A = None
    else:
        X, A = _inputs(data.a_facts, data.a_task_of, data.instructions, cfg, actions=True)
        y = data.a_label.astype(np.int64)
        groups = data.a_group
    tr, va = _split(groups, ts.val_fraction, ts.seed)
    Xt = torch.from_numpy(X)
    At = torch.from_numpy(A) if A is not None else None
    yt = torch.from_numpy(y)
    K = cfg.members
    params = _init(tensor_shapes(cfg), gen)
    opt = torch.optim.AdamW(list(params.values()), lr=ts.lr, weight_decay=ts.weight_decay)
    boot = torch.from_numpy(rng.poisson(1.0, size=(K, len(y))).astype(np.float32)) if K > 1 else torch.ones(1, len(y))
    steps_per_epoch = max(1, int(np.ceil(len(tr) / ts.batch_size)))
    total = ts.epochs * steps_per_epoch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=ts.lr, total_steps=total, pct_start=0.1)
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=total, desc=f"train {cfg.kind}", unit="step", file=sys.stderr)

    def loss_on(idx, weights=None):
        xb = Xt[idx]
        if cfg.kind == "scorer":
            z = _t_scorer(params, xb)
            per = torch.nn.functional.binary_cross_entropy_with_logits(
                z, yt[idx].expand(K, -1), reduction="none")
        else:
            z = _t_prior(params, xb, At[idx])
            per = torch.stack([torch.nn.functional.cross_entropy(z[k], yt[idx], reduction="none") for k in range(K)])
        if weights is None:
            return per.mean()
        return (per * weights).sum() / weights.sum().clamp(min=1.0)

    curve = []
    step = 0
    stopped_early = False
    for epoch in range(ts.epochs):
        perm = tr[rng.permutation(len(tr))]
        run = 0.0
        for b in range(steps_per_epoch):
            idx = torch.from_numpy(perm[b * ts.batch_size:(b + 1) * ts.batch_size])
            if len(idx) == 0:
                continue
            loss = loss_on(idx, boot[:, idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
            if step < total - 1:
                sched.step()
            step += 1
            run += loss.item()
            if bar is not None:
                bar.update(1)
        with torch.no_grad():
            val = float(loss_on(torch.from_numpy(va))) if len(va) else float("nan")
        curve.append({"epoch": epoch + 1, "train_loss": run / steps_per_epoch, "val_loss": val})
        if log is not None:
            log(curve[-1])
        if time.perf_counter() - t0 > ts.time_budget_s:
            stopped_early = True
            break
    if bar is not None:
        bar.close()
    tensors = {k: v.detach().numpy().astype(np.float32) for k, v in params.items()}
    metrics: dict = {"kind": cfg.kind, "examples": int(len(y)), "train_examples": int(len(tr)),
                     "val_examples": int(len(va)), "epochs": len(curve), "steps": step,
                     "train_loss": curve[-1]["train_loss"] if curve else None,
                     "val_loss": curve[-1]["val_loss"] if curve else None,
                     "initial_train_loss": curve[0]["train_loss"] if curve else None,
                     "stopped_by_budget": stopped_early, "train_s": round(time.perf_counter() - t0, 2)}
    if len(va):
        if cfg.kind == "scorer":
            phi = scorer_forward(tensors, X[va]).mean(0)
            metrics["val_mae"] = float(np.abs(phi - y[va]).mean())
        else:
            lg = prior_forward(tensors, X[va], A[va])
            pr = np.exp(lg - lg.max(-1, keepdims=True))
            pr = (pr / pr.sum(-1, keepdims=True)).mean(0)
            metrics["val_top1"] = float((pr.argmax(1) == y[va]).mean())
    meta = {"training": {**metrics, "settings": asdict(ts), "dataset": dict(getattr(data, "meta", {})),
                         "curve": curve}}
    return LearnedCheckpoint(cfg, tensors, meta), metrics


__all__ = ["CHECKPOINT_DIR", "FORMAT", "LearnedCheckpoint", "LearnedConfig", "TrainSettings",
           "default_checkpoint", "load_checkpoint", "prior_forward", "save_checkpoint", "scorer_forward",
           "tensor_shapes", "train_model"]
