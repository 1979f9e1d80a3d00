"""World-model checkpoints: one safetensors file with a JSON header. No pickle.

The safetensors metadata holds one key, ``uamcts``, a JSON object::

    format            "uamcts-world-model"
    format_version    1
    vocabulary_hash   uamcts.domain.vocabulary.vocabulary_hash() of the scene it was trained on
    config            the WMConfig (members, hidden sizes, heads, residual, ...)
    normalisation     feature mean / std and feature-delta mean / std (lists of floats)
    source            "symbolic" or "physics": where the training transitions came from
    dataset, training free-form provenance (manifest counts, command, time, steps)
    tensors_sha256    sha256 over every tensor's name, dtype, shape and bytes, in name order
    header_sha256     sha256 over the canonical JSON of all the above (the normalisation and the
                      config included): see :mod:`uamcts.models.safetensors_io`

Loading checks, in order: the file exists; it parses as safetensors; the header is there and is
JSON of this format; the vocabulary hash equals the scene's; the tensor and header checksums
match (a flipped byte in the data section or a changed digit in the header is caught) and every
tensor value is finite; the normalisation is finite with every standard deviation > 0; the tensor
shapes fit the config. Any failure is a :class:`CheckpointError` naming the file and the reason.

A checkpoint path may be the ``.safetensors`` file or the directory that holds ``model.safetensors``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uamcts.errors import CheckpointError
from uamcts.models.safetensors_io import MODEL_FILE, verify_checksums, write_checkpoint_file
from uamcts.domain.vocabulary import vocabulary_hash

from .network import Normaliser, WMConfig, output_layout, structure_for, tower_dims

FORMAT = "uamcts-world-model"
FORMAT_VERSION = 1
CHECKPOINT_DIR = Path(__file__).resolve().parent.parent / "checkpoints"
#: shipped checkpoints, best first: a physics-only one if it is ever trained, the one trained on
#: physics and symbolic data together (shipped), the symbolic one (kept for comparison)
DEFAULT_NAMES = ("wm_physics", "wm_mixed", "wm_symbolic")


@dataclass
class Checkpoint:
    config: WMConfig
    normaliser: Normaliser
    tensors: dict[str, np.ndarray]
    source: str = "symbolic"
    meta: dict = field(default_factory=dict)  # dataset / training provenance
    path: Path | None = None

    @property
    def vocabulary_hash(self) -> str:
        return self.meta.get("vocabulary_hash", vocabulary_hash())


def resolve_path(path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / MODEL_FILE
    return p


def default_checkpoint() -> Path:
    """The shipped default checkpoint: the first of :data:`DEFAULT_NAMES` present (``wm_mixed``)."""
    for name in DEFAULT_NAMES:
        p = CHECKPOINT_DIR / name / MODEL_FILE
        if p.is_file():
            return p
    raise CheckpointError(
        f"no shipped world-model checkpoint in {CHECKPOINT_DIR} (looked for {', '.join(DEFAULT_NAMES)})")


def save_checkpoint(path, ckpt: Checkpoint) -> Path:
    """Write ``ckpt`` atomically to ``path`` (a file, or a directory that gets model.safetensors)."""
    header = {**ckpt.meta, "format": FORMAT, "format_version": FORMAT_VERSION,
              "vocabulary_hash": vocabulary_hash(), "config": ckpt.config.to_dict(),
              "normalisation": ckpt.normaliser.to_dict(), "source": ckpt.source}
    return write_checkpoint_file(path, ckpt.tensors, header)


def read_header(path) -> dict:
    """The JSON header of a checkpoint, unchecked beyond parsing (for reports)."""
    p = resolve_path(path)
    try:
        with open(p, "rb") as f:
            n = int.from_bytes(f.read(8), "little")
            if n <= 0 or n > 100_000_000:
                raise ValueError("bad header length")
            head = json.loads(f.read(n))
        return json.loads(head["__metadata__"]["uamcts"])
    except FileNotFoundError:
        raise CheckpointError(f"world-model checkpoint {p} does not exist") from None
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"world-model checkpoint {p} is damaged: unreadable header ({err})") from None


def load_checkpoint(path=None) -> Checkpoint:
    """Load and check a checkpoint (the shipped default when ``path`` is None)."""
    from uamcts.models.safetensors_io import read_checkpoint_file

    p = default_checkpoint() if path is None else resolve_path(path)
    header, tensors = read_checkpoint_file(p, "world-model checkpoint")
    if header.get("format") != FORMAT:
        raise CheckpointError(f"{p} is not a uamcts world-model checkpoint (format {header.get('format')!r})")
    if int(header.get("format_version", -1)) != FORMAT_VERSION:
        raise CheckpointError(
            f"world-model checkpoint {p} has format version {header.get('format_version')}, this uamcts "
            f"reads {FORMAT_VERSION}")
    if header.get("vocabulary_hash") != vocabulary_hash():
        raise CheckpointError(
            f"world-model checkpoint {p} was trained for scene vocabulary {header.get('vocabulary_hash')}, "
            f"but this scene's vocabulary is {vocabulary_hash()}; retrain it (uamcts train-wm)")
    verify_checksums(p, "world-model checkpoint", header, tensors)
    try:
        cfg = WMConfig.from_dict(header["config"])
        norm = Normaliser.from_dict(header["normalisation"])
    except Exception as err:  # noqa: BLE001
        raise CheckpointError(f"world-model checkpoint {p} is damaged: bad config or normalisation ({err})") from None
    _check_shapes(p, cfg, tensors)
    meta = {k: v for k, v in header.items() if k not in ("config", "normalisation")}
    return Checkpoint(cfg, norm, tensors, header.get("source", "unknown"), meta, p)


def _check_shapes(p: Path, cfg: WMConfig, tensors: dict[str, np.ndarray]) -> None:
    out = output_layout(structure_for(cfg))
    K = cfg.members
    want = {}
    for prefix, dims in tower_dims(cfg, out).items():
        for i, (a, b) in enumerate(zip(dims[:-1], dims[1:])):
            want[f"{prefix}weights.{i}"] = (K, a, b)
            want[f"{prefix}biases.{i}"] = (K, 1, b)
    want.update({"gain_cat": (K, 1, 1), "gain_bit": (K, 1, 1)})
    for name, shape in want.items():
        if name not in tensors:
            raise CheckpointError(f"world-model checkpoint {p} is damaged: tensor {name} is missing")
        if tuple(tensors[name].shape) != shape:
            raise CheckpointError(
                f"world-model checkpoint {p} is damaged: tensor {name} has shape "
                f"{tuple(tensors[name].shape)}, the config needs {shape}")


__all__ = ["CHECKPOINT_DIR", "Checkpoint", "MODEL_FILE", "default_checkpoint", "load_checkpoint",
           "read_header", "resolve_path", "save_checkpoint"]
