"""Sweeps that differ in one setting, side by side (uamcts.agent.trend)."""

from __future__ import annotations

import pytest

from uamcts.agent.trend import DEFAULT, plot_trend, render_trend_md, setting_value, trend


def _config(**per_method):
    return {"agent": {m: {"method": m, "prior_options": opts, "num_simulations": 64}
                      for m, opts in per_method.items()}}


def _rows(method, successes, world="symbolic"):
    # one row per seed of T1; ``successes``: a string of 1s and 0s, seed by seed
    return [{"task": "T1", "method": method, "seed": s, "world": world, "success": c == "1",
             "simulations": 100 if c == "1" else 600, "steps": 10, "feasibility_violations": int(s == 0),
             "wall_time_s": 1.0} for s, c in enumerate(successes)]


def test_the_setting_is_read_dotted_from_every_method_and_defaults_where_unset():
    assert setting_value(_config(full={"mix": 0.96}, **{"wm+llm": {"mix": 0.96}}), "prior_options.mix") == 0.96
    assert setting_value(_config(full={}), "prior_options.mix") == DEFAULT
    assert setting_value(_config(full={}), "num_simulations") == 64
    assert setting_value({"agent": {}}, "prior_options.mix") == DEFAULT
    with pytest.raises(ValueError, match="differs between the methods"):
        setting_value(_config(full={"mix": 0.9}, **{"wm+llm": {"mix": 0.95}}), "prior_options.mix")


def test_points_are_ordered_default_first_then_by_value_with_paired_tests():
    points = [
        (0.98, _rows("full", "1100") + _rows("wm+llm", "1000")),
        (DEFAULT, _rows("full", "1111") + _rows("wm+llm", "1111")),
        (0.96, _rows("full", "1111") + _rows("wm+llm", "0110")),
    ]
    res = trend(points)
    assert res["values"] == [DEFAULT, 0.96, 0.98] and res["methods"] == ["wm+llm", "full"]
    at96 = res["points"][1]
    assert at96["methods"]["full"]["success_rate"] == 1.0 and at96["methods"]["wm+llm"]["successes"] == 2
    assert at96["paired"]["full vs wm+llm"] == {"pairs": 4, "both": 2, "neither": 0, "only_a": 2,
                                                "only_b": 0, "p": 0.5}
    assert res["points"][0]["paired"]["full vs wm+llm"]["p"] == 1.0
    md = render_trend_md(res, "prior_options.mix", ["a", "b"])
    assert "World: symbolic." in md and "| default |" in md
    assert "| 0.96 | 50% [15-85] / 100 / 2.5% | 100% [51-100] / 100 / 2.5% | full vs wm+llm: 2 / 0 (p = 0.50) |" in md
    with pytest.raises(ValueError, match="same value"):
        trend([(0.96, points[0][1]), (0.96, points[2][1])])


def test_sweeps_of_different_worlds_say_so_and_the_plot_is_written(tmp_path):
    res = trend([(DEFAULT, _rows("full", "11", world="physics")), (0.96, _rows("full", "10"))])
    md = render_trend_md(res, "prior_options.mix")
    assert "| default (physics) |" in md and "| 0.96 (symbolic) |" in md
    assert "Worlds: physics, symbolic" in md
    path = plot_trend(res, "prior_options.mix", tmp_path / "t" / "trend.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_unknown_setting_is_an_unknown_name_listing_the_valid_keys():
    from uamcts.agent.trend import check_setting_key, setting_keys
    from uamcts.errors import UnknownNameError

    for key in ("nope.nope", "nope", "num_simulations.x", "planner.nope", "prior_options",
                "planner_resolved"):
        with pytest.raises(UnknownNameError, match=f"unknown setting {key!r}") as err:
            setting_value(_config(full={}), key)
        assert "num_simulations" in str(err.value) and "prior_options.<option>" in str(err.value)
    for key in ("prior_options.mix", "scorer_options.noise", "num_simulations", "world",
                "planner.horizon", "planner_resolved.c_u_max", "motion_revision", "timestep"):
        check_setting_key(key)
    assert "strict_backends" in setting_keys()


def test_a_nested_option_value_is_compared_by_its_json():
    config = _config(full={"extra": {"b": 1, "a": [1, 2]}})
    assert setting_value(config, "prior_options.extra") == '{"a": [1, 2], "b": 1}'
