"""Checkpoints: round trips give identical predictions; foreign or damaged files are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import CheckpointError
from uamcts.models.world_model import checkpoint as CK
from uamcts.models.world_model.inference import NumpyEnsemble, TorchEnsemble


def _pred(model, data, n=300):
    return model.predict(data.facts[:n], data.features[:n], data.actions[:n])


def test_round_trip_gives_identical_predictions(tiny_ckpt, tiny_data, tmp_path):
    ck = CK.load_checkpoint(tiny_ckpt[0])
    again = CK.save_checkpoint(tmp_path / "copy", ck)
    ck2 = CK.load_checkpoint(again)
    a, b = _pred(NumpyEnsemble(ck), tiny_data), _pred(NumpyEnsemble(ck2), tiny_data)
    assert np.array_equal(a.next_facts, b.next_facts)
    assert np.array_equal(a.next_features, b.next_features)
    assert np.array_equal(a.p_success, b.p_success) and np.array_equal(a.u_wm, b.u_wm)
    assert ck2.config == ck.config and ck2.source == "symbolic"
    assert ck2.meta["vocabulary_hash"] == ck.meta["vocabulary_hash"]


def test_file_and_directory_paths(tiny_ckpt):
    d = tiny_ckpt[0]
    assert CK.load_checkpoint(d).path == CK.load_checkpoint(d / "model.safetensors").path


def test_mismatched_vocabulary_is_refused(tiny_ckpt, tmp_path, monkeypatch):
    ck = CK.load_checkpoint(tiny_ckpt[0])
    monkeypatch.setattr(CK, "vocabulary_hash", lambda: "feedfacefeedface")
    p = CK.save_checkpoint(tmp_path / "other", ck)
    monkeypatch.undo()
    with pytest.raises(CheckpointError) as err:
        CK.load_checkpoint(p)
    msg = str(err.value)
    assert str(p) in msg and "vocabulary" in msg and "feedfacefeedface" in msg


def _copy(src, dst):
    dst.write_bytes(src.read_bytes())
    return dst


def test_damaged_files_are_refused(tiny_ckpt, tmp_path):
    src = tiny_ckpt[0] / "model.safetensors"
    raw = src.read_bytes()
    # truncated
    p = tmp_path / "trunc.safetensors"
    p.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match=r"trunc\.safetensors is damaged"):
        CK.load_checkpoint(p)
    # one flipped byte in the tensor data
    p = tmp_path / "flip.safetensors"
    b = bytearray(raw)
    b[-100] ^= 0xFF
    p.write_bytes(bytes(b))
    with pytest.raises(CheckpointError, match="checksum"):
        CK.load_checkpoint(p)
    # garbage
    p = tmp_path / "junk.safetensors"
    p.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="junk.safetensors"):
        CK.load_checkpoint(p)
    # missing
    with pytest.raises(CheckpointError, match="does not exist"):
        CK.load_checkpoint(tmp_path / "nothing.safetensors")


def test_foreign_safetensors_file_is_refused(tmp_path):
    from safetensors.numpy import save_file

    p = tmp_path / "foreign.safetensors"
    save_file({"w": np.zeros(3, np.float32)}, str(p))
    with pytest.raises(CheckpointError, match="no uamcts header"):
        CK.load_checkpoint(p)


def test_header_is_json_with_config_and_normalisation(tiny_ckpt):
    h = CK.read_header(tiny_ckpt[0])
    assert h["format"] == "uamcts-world-model" and h["source"] == "symbolic"
    assert set(h["normalisation"]) == {"feat_mean", "feat_std", "delta_mean", "delta_std"}
    assert h["config"]["members"] == 3
    json.dumps(h)


def test_no_pickle_anywhere(tiny_ckpt):
    raw = (tiny_ckpt[0] / "model.safetensors").read_bytes()
    assert b"\x80\x04" not in raw[:2]  # not a pickle stream
    n = int.from_bytes(raw[:8], "little")
    json.loads(raw[8:8 + n])  # a safetensors JSON header


def test_torch_and_numpy_paths_agree(tiny_ckpt, tiny_data):
    ck = CK.load_checkpoint(tiny_ckpt[0])
    a, b = _pred(NumpyEnsemble(ck), tiny_data), _pred(TorchEnsemble(ck), tiny_data)
    assert np.array_equal(a.next_facts, b.next_facts)
    assert np.allclose(a.p_success, b.p_success, atol=1e-5)
    assert np.allclose(a.u_wm, b.u_wm, atol=1e-5)
    assert np.allclose(a.next_features, b.next_features, atol=1e-4)
