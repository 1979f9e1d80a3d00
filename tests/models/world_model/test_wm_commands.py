"""The collect / train-wm / eval-wm commands end to end on a tiny symbolic dataset."""

from __future__ import annotations

import json

import pytest

from uamcts.cli import main


def test_collect_train_eval(tmp_path, capsys):
    data, ck, ev = tmp_path / "data", tmp_path / "ck", tmp_path / "ev"
    assert main(["collect", "--source", "symbolic", "--transitions", "1200", "--out", str(data),
                 "--shard-size", "400", "--no-progress"]) == 0
    assert "1200 transitions in 3 shards" in capsys.readouterr().out
    assert main(["collect", "--source", "symbolic", "--transitions", "1200", "--out", str(data),
                 "--shard-size", "400", "--no-progress"]) == 0  # resumed: nothing to do
    capsys.readouterr()
    assert main(["train-wm", "--data", str(data), "--out", str(ck), "--members", "2", "--hidden", "16",
                 "--epochs", "2", "--time-budget", "30", "--threads", "1", "--no-progress", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["source"] == "symbolic" and (ck / "loss_curves.png").is_file()
    assert main(["eval-wm", "--checkpoint", str(ck), "--transitions", "150", "--out", str(ev), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["checkpoint_source"] == "symbolic" and "h10_exact_match" in r
    assert (ev / "eval.json").is_file() and (ev / "calibration.png").is_file()


def test_errors_are_one_line_and_exit_2(tmp_path, capsys):
    assert main(["train-wm", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "x")]) == 2
    assert "not a world-model dataset" in capsys.readouterr().err
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00" * 64)
    assert main(["eval-wm", "--checkpoint", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.safetensors" in err and "damaged" in err and len(err.strip().splitlines()) == 1


def test_physics_collect_without_env_exits_2(tmp_path, capsys, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "uamcts.skills.env" else real(name, *a))
    assert main(["collect", "--transitions", "10", "--out", str(tmp_path / "p"), "--no-progress"]) == 2
    assert "the physics source needs uamcts.skills.env (not available)" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["train-wm", "--data", "d", "--out", "o", "--hidden", "a,b"]])
def test_bad_options_are_config_errors(argv, capsys):
    assert main(argv) == 2
