"""The project's checkpoint files: safetensors whose metadata holds a JSON header.

One writer and one reader for every kind (world model, learned scorer and prior): the same atomic
write, the same checksums, and "missing", "not safetensors", "no header" and "header not JSON"
refused the same way, with the file named.

Two checksums cover every number a model computes with:

* ``tensors_sha256``: sha256 over the tensors' names, dtypes, shapes and bytes;
* ``header_sha256``: sha256 over the canonical JSON (sorted keys, no spaces) of the whole header
  without this field, so the numbers kept in the header (the world model's normalisation, every
  config value) are covered, and through ``tensors_sha256`` the tensors too. A flipped digit
  anywhere is refused.

:func:`verify_checksums` also refuses tensors holding NaN or infinite values. A file written
before ``header_sha256`` existed has nothing covering its header numbers: it loads only when its
header is one recorded in :data:`KNOWN_UNCHECKSUMMED_HEADERS` (the shipped checkpoints as they
were), otherwise it is refused with the way to vouch for it:
``python -m uamcts.models.safetensors_io --add-header-checksum PATH`` (which checks the tensor
checksum and rewrites the header with its checksum, leaving every tensor byte as it was).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from uamcts.errors import CheckpointError


MODEL_FILE = "model.safetensors"
HEADER_DIGEST = "header_sha256"
TENSORS_DIGEST = "tensors_sha256"

#: header_digest() of the headers of the checkpoints shipped before header checksums existed
#: (verified then by their tensor checksum and their evaluation): copies of them still load
KNOWN_UNCHECKSUMMED_HEADERS: dict[str, str] = {
    "cb9faea333b184b703144f4ed26a65db4cb755e3c99dea546ccb46d346bc53c7": "models/checkpoints/prior_learned",
    "e5544fec52d68d88f61ddb90b331f8bfc61d898c3a82a25b018d6f54a91148e7": "models/checkpoints/scorer_learned",
    "cf7ea6b4e9e3dc6877ecabf3dc27b7b5235829208a23c544571db06f0abcde5d": "models/checkpoints/wm_mixed",
    "ae20a9820676d4ffd5972fdf619bf73650b1867b3cd321e90194634336d31f50": "models/checkpoints/wm_symbolic",
}


def tensors_digest(tensors: dict[str, np.ndarray]) -> str:
    """sha256 over the tensors' names, dtypes, shapes and bytes (the header's tensors_sha256)."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        a = np.ascontiguousarray(tensors[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def canonical_json(obj) -> bytes:
    """The one byte form of a JSON value the header checksum is taken over."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()


def header_digest(header: dict) -> str:
    """sha256 over the canonical JSON of ``header`` without its own ``header_sha256``."""
    return hashlib.sha256(canonical_json({k: v for k, v in header.items() if k != HEADER_DIGEST})).hexdigest()


def write_checkpoint_file(path, tensors: dict[str, np.ndarray], header: dict) -> Path:
    """Write float32 ``tensors`` and ``header`` (plus its tensors_sha256 and header_sha256)
    atomically to ``path``: a ``.safetensors`` file, or a directory that gets
    ``model.safetensors``. Checksums already in ``header`` are replaced."""
    from safetensors.numpy import save_file

    p = Path(path)
    if p.suffix != ".safetensors":
        p.mkdir(parents=True, exist_ok=True)
        p = p / MODEL_FILE
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
    tensors = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in tensors.items()}
    header = {k: v for k, v in header.items() if k not in (HEADER_DIGEST, TENSORS_DIGEST)}
    header[TENSORS_DIGEST] = tensors_digest(tensors)
    header[HEADER_DIGEST] = header_digest(header)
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


def verify_checksums(p: Path, what: str, header: dict, tensors: dict[str, np.ndarray]) -> None:
    """CheckpointError unless the tensors and every header number are what was written (see the
    module docstring) and every tensor value is finite."""
    if header.get(TENSORS_DIGEST) != tensors_digest(tensors):
        raise CheckpointError(f"{what} {p} is damaged: the tensor checksum does not match")
    if HEADER_DIGEST in header:
        if header[HEADER_DIGEST] != header_digest(header):
            raise CheckpointError(f"{what} {p} is damaged: the header checksum does not match (a number "
                                  "or setting in its header was changed)")
    elif header_digest(header) not in KNOWN_UNCHECKSUMMED_HEADERS:
        raise CheckpointError(
            f"{what} {p} was written without a header checksum, so the numbers in its header "
            "(normalisation, configuration) cannot be verified; if you trust the file, add one with "
            f"python -m uamcts.models.safetensors_io --add-header-checksum {p}")
    for name in sorted(tensors):
        if not np.all(np.isfinite(tensors[name])):
            raise CheckpointError(f"{what} {p} is damaged: tensor {name} holds NaN or infinite values")


def read_checked(path, default_dir: Path, what: str, fmt: str, version: int) -> tuple[dict, dict[str, np.ndarray], Path]:
    """``(header, tensors, file)`` of a checkpoint of format ``fmt`` (a directory or file; the
    shipped ``default_dir`` when None): its format, version, the vocabulary it was trained on and
    its checksums checked, each refusal a CheckpointError naming the file."""
    from uamcts.domain.vocabulary import vocabulary_hash

    p = Path(path) if path is not None else Path(default_dir)
    if p.is_dir():
        p = p / MODEL_FILE
    header, tensors = read_checkpoint_file(p, what)
    if header.get("format") != fmt:
        raise CheckpointError(f"{p} is not a uamcts {what}")
    if int(header.get("format_version", -1)) != version:
        raise CheckpointError(f"{what} {p} has format version {header.get('format_version')}, "
                              f"this uamcts reads {version}")
    if header.get("vocabulary_hash") != vocabulary_hash():
        raise CheckpointError(f"{what} {p} was trained on another vocabulary of facts")
    verify_checksums(p, what, header, tensors)
    return header, tensors, p


def add_header_checksum(path) -> Path:
    """Give a checkpoint written before header checksums its ``header_sha256`` (you vouch for
    its header numbers); its tensor checksum must match. Tensors are rewritten byte for byte."""
    p = Path(path)
    if p.is_dir():
        p = p / MODEL_FILE
    header, tensors = read_checkpoint_file(p, "checkpoint")
    if header.get(TENSORS_DIGEST) != tensors_digest(tensors):
        raise CheckpointError(f"checkpoint {p} is damaged: the tensor checksum does not match")
    return write_checkpoint_file(p, tensors, header)


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m uamcts.models.safetensors_io",
                                     description="checkpoint file maintenance")
    parser.add_argument("--add-header-checksum", nargs="+", metavar="PATH", required=True,
                        help="add header_sha256 to checkpoints written before it existed")
    args = parser.parse_args(argv)
    for path in args.add_header_checksum:
        try:
            print(add_header_checksum(path))
        except CheckpointError as err:
            print(f"error: {err}")
            return 2
    return 0


__all__ = ["HEADER_DIGEST", "KNOWN_UNCHECKSUMMED_HEADERS", "MODEL_FILE", "add_header_checksum", "canonical_json",
           "header_digest", "read_checkpoint_file", "tensors_digest", "verify_checksums", "write_checkpoint_file"]


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
