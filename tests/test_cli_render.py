"""`uamcts render` writes a real image of the initial scene; bad names exit 2 with the choices."""

from __future__ import annotations

import json

import numpy as np

from uamcts.cli import main


def test_render_writes_png(tmp_path, capsys):
    out = tmp_path / "scene.png"
    assert main(["render", "--task", "T3", "--seed", "2", "--size", "96", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["task"] == "T3" and "in(knife,drawer)" in info["facts"]
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.shape == (60, 96, 3)
    assert img.std() > 10  # a scene, not a blank frame


def test_render_eye_in_hand_square(tmp_path):
    out = tmp_path / "eye.png"
    assert main(["render", "--camera", "robotview", "--size", "64", "--out", str(out)]) == 0
    import imageio.v3 as iio

    assert iio.imread(out).shape == (64, 64, 3)


def test_bad_names_exit_2_listing_choices(tmp_path, capsys):
    out = str(tmp_path / "x.png")
    assert main(["render", "--task", "T9", "--out", out]) == 2
    assert "T1, T2, T3, T4, T5" in capsys.readouterr().err
    assert main(["render", "--layout", "mansion", "--out", out]) == 2
    assert "galley" in capsys.readouterr().err
    assert main(["render", "--robot", "R2D2", "--out", out]) == 2
    assert "Panda" in capsys.readouterr().err
    assert main(["render", "--camera", "drone", "--out", out]) == 2
    assert "overview" in capsys.readouterr().err
    assert main(["render", "--out", str(tmp_path / "x.jpg")]) == 2
    assert not (tmp_path / "x.jpg").exists()
