"""Reading the project's checkpoints: safetensors files whose metadata holds a JSON header.

One reader for every kind (world model, learned scorer and prior), so that "missing", "not
safetensors", "no header" and "header not JSON" are refused the same way, with the file named.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from uamcts.errors import CheckpointError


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


__all__ = ["read_checkpoint_file"]
