"""Checkpoint checksums cover every number a model computes with, header numbers included.

Built on copies of the shipped checkpoints (no training): a changed digit in the header, a
degenerate normalisation or a NaN weight is refused with a CheckpointError; files written before
the header checksum load only when their header is a known one.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from uamcts.errors import CheckpointError
from uamcts.models.safetensors_io import (
    HEADER_DIGEST,
    KNOWN_UNCHECKSUMMED_HEADERS,
    add_header_checksum,
    header_digest,
    read_checkpoint_file,
    write_checkpoint_file,
)
from uamcts.models.learned import network as LN
from uamcts.models.world_model import checkpoint as CK
from uamcts.models.world_model.network import Normaliser

SHIPPED = CK.CHECKPOINT_DIR


def _raw(path):
    """(metadata text, tensors) of a safetensors file, unchecked."""
    from safetensors import safe_open

    with safe_open(str(path), framework="numpy") as f:
        return f.metadata()["uamcts"], {k: f.get_tensor(k) for k in f.keys()}


def _write_raw(path, header_text: str, tensors) -> None:
    from safetensors.numpy import save_file

    save_file(tensors, str(path), metadata={"uamcts": header_text})


def _edit_header(src, dst, edit):
    text, tensors = _raw(src)
    _write_raw(dst, edit(text), tensors)
    return dst


def test_shipped_checkpoints_carry_both_checksums():
    for name in ("wm_mixed", "wm_symbolic", "prior_learned", "scorer_learned"):
        h, _ = read_checkpoint_file(SHIPPED / name / "model.safetensors", name)
        assert h[HEADER_DIGEST] == header_digest(h), name
    assert CK.load_checkpoint().path.parent.name == "wm_mixed"
    LN.load_checkpoint(None, kind="prior")
    LN.load_checkpoint(None, kind="scorer")


def test_a_changed_digit_of_the_normalisation_is_refused(tmp_path):
    def flip(text):
        m = re.search(r'"feat_mean": \[(-?\d+\.\d*?)(\d)', text)
        d = m.group(2)
        return text[:m.start(2)] + ("1" if d != "1" else "2") + text[m.end(2):]

    p = _edit_header(SHIPPED / "wm_mixed" / "model.safetensors", tmp_path / "flip.safetensors", flip)
    with pytest.raises(CheckpointError, match=r"flip\.safetensors is damaged: the header checksum"):
        CK.load_checkpoint(p)


@pytest.mark.parametrize("edit", [
    lambda h: h["config"].update(residual=False),  # no shape changes with it
    lambda h: h.update(source="physics"),
    lambda h: h["normalisation"]["delta_std"].__setitem__(3, h["normalisation"]["delta_std"][3] * 1.001),
])
def test_any_changed_header_value_of_the_world_model_is_refused(tmp_path, edit):
    def change(text):
        h = json.loads(text)
        edit(h)
        return json.dumps(h)

    p = _edit_header(SHIPPED / "wm_symbolic" / "model.safetensors", tmp_path / "m.safetensors", change)
    with pytest.raises(CheckpointError, match="header checksum does not match"):
        CK.load_checkpoint(p)


def test_a_changed_config_of_a_learned_model_is_refused(tmp_path):
    def change(text):
        h = json.loads(text)
        h["config"]["action_onehot"] = False  # the input layout, invisible in the shapes
        return json.dumps(h)

    p = _edit_header(SHIPPED / "prior_learned" / "model.safetensors", tmp_path / "p.safetensors", change)
    with pytest.raises(CheckpointError, match="header checksum does not match"):
        LN.load_checkpoint(p, kind="prior")


@pytest.mark.parametrize("field, index, value, words", [
    ("feat_std", 5, 0.0, r"feat_std\[5\] is 0\.0"),
    ("delta_std", 0, -1.0, r"delta_std\[0\] is -1\.0"),
    ("feat_mean", 2, float("nan"), "non-finite"),
    ("delta_std", 1, float("nan"), "non-finite"),
])
def test_degenerate_normalisation_is_refused_even_with_valid_checksums(tmp_path, field, index, value, words):
    ck = CK.load_checkpoint(SHIPPED / "wm_symbolic")
    arrs = {k: getattr(ck.normaliser, k).copy() for k in ("feat_mean", "feat_std", "delta_mean", "delta_std")}
    arrs[field][index] = value
    ck.normaliser = Normaliser(**arrs)
    p = CK.save_checkpoint(tmp_path / "degenerate", ck)  # checksums written for these numbers
    with pytest.raises(CheckpointError, match=words):
        CK.load_checkpoint(p)


def test_nan_weights_are_refused_even_with_valid_checksums(tmp_path):
    ck = CK.load_checkpoint(SHIPPED / "wm_symbolic")
    ck.tensors = dict(ck.tensors)
    w = ck.tensors["weights.0"].copy()
    w[0, 0, 0] = np.nan
    ck.tensors["weights.0"] = w
    p = CK.save_checkpoint(tmp_path / "nan", ck)
    with pytest.raises(CheckpointError, match="tensor weights.0 holds NaN"):
        CK.load_checkpoint(p)
    sc = LN.load_checkpoint(None, kind="scorer")
    sc.tensors = {**sc.tensors, "b2": np.full_like(sc.tensors["b2"], np.inf)}
    p = LN.save_checkpoint(tmp_path / "inf", sc)
    with pytest.raises(CheckpointError, match="tensor b2 holds NaN or infinite"):
        LN.load_checkpoint(p, kind="scorer")


def _old_format(src, dst):
    """``src`` as the writer before header checksums wrote it."""
    def strip(text):
        h = json.loads(text)
        del h[HEADER_DIGEST]
        return json.dumps(h)

    return _edit_header(src, dst, strip)


def test_old_format_copies_of_the_shipped_checkpoints_still_load(tmp_path):
    for name in ("wm_mixed", "wm_symbolic"):
        p = _old_format(SHIPPED / name / "model.safetensors", tmp_path / f"{name}.safetensors")
        h, _ = read_checkpoint_file(p, name)
        assert HEADER_DIGEST not in h and header_digest(h) in KNOWN_UNCHECKSUMMED_HEADERS
        a, b = CK.load_checkpoint(p), CK.load_checkpoint(SHIPPED / name)
        assert all(np.array_equal(a.tensors[k], b.tensors[k]) for k in a.tensors)
    p = _old_format(SHIPPED / "scorer_learned" / "model.safetensors", tmp_path / "s.safetensors")
    LN.load_checkpoint(p, kind="scorer")


def test_other_old_format_files_are_refused_until_vouched_for(tmp_path):
    ck = CK.load_checkpoint(SHIPPED / "wm_symbolic")
    ck.meta = {**ck.meta, "training": {"note": "trained elsewhere"}}
    new = CK.save_checkpoint(tmp_path / "mine", ck)
    old = _old_format(new, tmp_path / "old.safetensors")
    with pytest.raises(CheckpointError, match="without a header checksum.*--add-header-checksum"):
        CK.load_checkpoint(old)
    _, before = _raw(old)
    add_header_checksum(old)
    _, after = _raw(old)
    assert all(before[k].tobytes() == after[k].tobytes() for k in before)  # no weight touched
    CK.load_checkpoint(old)


def test_vouching_needs_intact_tensors(tmp_path):
    text, tensors = _raw(SHIPPED / "prior_learned" / "model.safetensors")
    h = json.loads(text)
    del h[HEADER_DIGEST]
    tensors["bo"] = tensors["bo"] + 1.0
    _write_raw(tmp_path / "bad.safetensors", json.dumps(h), tensors)
    with pytest.raises(CheckpointError, match="tensor checksum"):
        add_header_checksum(tmp_path / "bad.safetensors")


def test_rewriting_replaces_stale_checksums(tmp_path):
    h, t = read_checkpoint_file(SHIPPED / "scorer_learned" / "model.safetensors", "s")
    h = {**h, "training": {"edited": True}}  # the old header_sha256 no longer fits: replaced
    p = write_checkpoint_file(tmp_path / "s", t, h)
    LN.load_checkpoint(p, kind="scorer")
