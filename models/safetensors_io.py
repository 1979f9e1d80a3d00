"""The project's checkpoint files: safetensors whose metadata holds a JSON header.

One writer and one reader for every kind (world model, learned scorer and prior): the same atomic
write, the same tensor checksum, and "missing", "not safetensors", "no header" and "header not
JSON" refused the same way, with the file named.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from uamcts.errors import CheckpointError


MODEL_FILE = "model.safetensors"


def tensors_digest(tensors: dict[str, np.ndarray]) -> str:
    """sha256 over the tensors' names, dtypes, shapes and bytes (the header's tensors_sha256)."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_checkpoint_file(path, tensors: dict[str, np.ndarray], header: dict) -> Path:
    """Write float32 ``tensors`` and ``header`` (plus their tensors_sha256) atomically to ``path``:
    a ``.safetensors`` file, or a directory that gets ``model.safetensors``."""
    from safetensors.numpy import save_file

    p = Path(path)
    if p.suffix != ".safetensors":
        p.mkdir(parents=True, exist_ok=True)
        p = p / MODEL_FILE
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in tensors.items()}
    header = {**header, "tensors_sha256": tensors_digest(tensors)}
    tmp = p.with_name(p.name + f".tmp{os.getpid()}")
    save_file(tensors, str(tmp), metadata={"uamcts": json.dumps(header)})
    os.chmod(tmp, 0o644)
    os.replace(tmp, p)
    return p


def read_checkpoint_file(p: Path, what: str) -> tuple[dict, dict[str, np.ndarray]]:
    """``(header, tensors)`` of the checkpoint file ``p``; ``what`` names it in errors
    (e.g. "world-model checkpoint"). The header's content is for the caller to check."""
    from safetensors import safe_open

    if not p.is_file():
        raise CheckpointError(f"{what} {p} does not exist")
    try:
        with safe_open(str(p), framework="numpy") as f:
            md = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as err:  # noqa: BLE001 - safetensors raises several types
        raise CheckpointError(f"{what} {p} is damaged: not a readable safetensors file ({err})") from None
    if "uamcts" not in md:
        raise CheckpointError(f"{what} {p} is damaged: no uamcts header")
    try:
        header = json.loads(md["uamcts"])
    except ValueError as err:
        raise CheckpointError(f"{what} {p} is damaged: the header is not JSON ({err})") from None
    return header, tensors


__all__ = ["MODEL_FILE", "read_checkpoint_file", "tensors_digest", "write_checkpoint_file"]
