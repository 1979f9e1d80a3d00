"""Episode-by-episode comparison of two sweeps (uamcts.agent.compare)."""

from __future__ import annotations

import math

from uamcts.agent.compare import (OUTCOME_FIELDS, compare_rows, episode_label, match_key,
                                  outcome_differences, render_comparison)


def _row(task="T1", method="full", seed=0, **over):
    row = {"task": task, "method": method, "seed": seed, "world": "physics", "layout": "galley",
           "robot": "Panda", "reworded_instruction": None, "config_hash": "abc", "code": "c1",
           "success": True, "end_reason": "success", "steps": 18, "simulations": 57,
           "feasibility_violations": 0, "violations": 0, "violation_kinds": {},
           "sim_time_s": 141.2, "wall_time_s": 30.0, "plan_wall_s": 2.0, "exec_wall_s": 28.0}
    row.update(over)
    return row


def test_the_same_rows_under_another_configuration_and_code_match_and_are_the_same():
    a = [_row(seed=s) for s in range(3)] + [_row(method="wm", seed=0, success=False,
                                                 end_reason="step_limit", simulations=2500)]
    b = [dict(r, config_hash="other", code="c2", wall_time_s=r["wall_time_s"] / 2) for r in a]
    res = compare_rows(a, b)
    assert res["matched"] == 4 and res["same"] == 4 and res["different"] == 0
    assert res["only_a"] == [] and res["only_b"] == [] and res["differences"] == []
    assert list(res["methods"]) == ["wm", "full"]  # the methods' own order
    assert res["methods"]["full"]["episodes"] == 3 and res["methods"]["full"]["same"] == 3
    assert math.isclose(res["methods"]["full"]["wall_ratio"], 0.5)
    assert math.isclose(res["wall_time_s"]["ratio"], 0.5)
    assert res["codes"] == {"a": ["c1"], "b": ["c2"]}


def test_every_outcome_field_that_differs_is_named_and_wall_times_are_not_outcomes():
    a = _row()
    for field, other in (("success", False), ("end_reason", "step_limit"), ("steps", 19),
                         ("simulations", 58), ("violations", 1), ("sim_time_s", 141.2000001)):
        assert outcome_differences(a, dict(a, **{field: other})) == {field: [a[field], other]}
    # the feasibility count is read from the kinds (by the present FEASIBILITY_KINDS)
    assert outcome_differences(a, dict(a, violation_kinds={"collision": 1})) == {
        "violation_kinds": [{}, {"collision": 1}], "feasibility_violations": [0, 1]}
    assert outcome_differences(a, dict(a, violation_kinds={"timeout": 1})) == {
        "violation_kinds": [{}, {"timeout": 1}]}
    assert set(OUTCOME_FIELDS) == {"success", "end_reason", "steps", "simulations",
                                   "feasibility_violations", "violations", "violation_kinds",
                                   "sim_time_s"}
    assert outcome_differences(a, dict(a, wall_time_s=99.0, plan_wall_s=9.0, code="x")) == {}


def test_differences_and_episodes_on_one_side_only_are_listed():
    a = [_row(seed=0), _row(seed=1), _row(task="T2", seed=0)]
    b = [_row(seed=0, simulations=60, steps=19), _row(seed=1), _row(task="T3", seed=0)]
    res = compare_rows(a, b)
    assert res["matched"] == 2 and res["same"] == 1 and res["different"] == 1
    assert res["differences"] == [{"episode": "T1 full s0",
                                   "fields": {"steps": [18, 19], "simulations": [57, 60]}}]
    assert res["only_a"] == ["T2 full s0"] and res["only_b"] == ["T3 full s0"]
    md = render_comparison(res, "A", "B")
    assert "1 of 2 matched episodes differ" in md
    assert "- T1 full s0: steps: 18 -> 19; simulations: 57 -> 60" in md
    assert "Only in A: 1 (T2 full s0)." in md and "Only in B: 1 (T3 full s0)." in md


def test_episodes_are_matched_by_layout_robot_world_and_rewording():
    base = _row()
    variants = [dict(base, layout="island"), dict(base, robot="UR5e"),
                dict(base, world="symbolic"), dict(base, reworded_instruction="Wash the mug...")]
    keys = {match_key(r) for r in [base, *variants]}
    assert len(keys) == 5
    assert match_key(dict(base, reworded_instruction="")) == match_key(base)  # none is none
    assert episode_label(variants[1]) == "T1 full s0 UR5e"
    assert episode_label(variants[3]) == "T1 full s0 reworded"
    res = compare_rows([base], variants)
    assert res["matched"] == 0 and len(res["only_b"]) == 4


def test_a_duplicate_row_counts_once_as_the_results_store_keeps_it():
    a = [_row(), _row(simulations=999)]
    res = compare_rows(a, [_row()])
    assert res["matched"] == 1 and res["same"] == 1


def test_the_listing_is_cut_at_max_listed():
    a = [_row(seed=s) for s in range(5)]
    b = [_row(seed=s, simulations=1) for s in range(5)]
    md = render_comparison(compare_rows(a, b), "A", "B", max_listed=2)
    assert md.count("\n- T1 full") == 2 and "and 3 more (--json lists all)" in md


def test_a_sim_time_tolerance_reads_small_gaps_as_the_same_and_nothing_else():
    # another CPU's kernels end a settle loop a few steps off: the discrete outcome is the same
    a = _row()
    near = dict(a, sim_time_s=a["sim_time_s"] + 0.9)
    assert outcome_differences(a, near) == {"sim_time_s": [141.2, near["sim_time_s"]]}
    assert outcome_differences(a, near, sim_time_tolerance=1.0) == {}
    assert outcome_differences(a, near, sim_time_tolerance=0.5) == {"sim_time_s": [141.2, near["sim_time_s"]]}
    # the tolerance is of simulated time only: a step more is a difference whatever it is
    assert outcome_differences(a, dict(near, steps=19), sim_time_tolerance=1.0) == {"steps": [18, 19]}
    # a missing time is never within a tolerance
    assert outcome_differences(a, dict(a, sim_time_s=None), sim_time_tolerance=10.0) == {
        "sim_time_s": [141.2, None]}


def test_compare_rows_reports_the_largest_sim_time_gap_and_the_tolerance_it_used():
    a = [_row(seed=s) for s in range(3)]
    b = [dict(a[0]), dict(a[1], sim_time_s=a[1]["sim_time_s"] + 0.25),
         dict(a[2], sim_time_s=a[2]["sim_time_s"] - 2.0)]
    exact = compare_rows(a, b)
    assert exact["different"] == 2 and exact["sim_time_tolerance_s"] == 0.0
    assert math.isclose(exact["max_sim_time_gap_s"], 2.0)
    loose = compare_rows(a, b, sim_time_tolerance=0.5)
    assert loose["different"] == 1 and loose["methods"]["full"]["same"] == 2
    assert [d["episode"] for d in loose["differences"]] == ["T1 full s2"]
    md = render_comparison(loose, "A", "B")
    assert "simulated time within 0.5 s" in md and "differs by up to 2.000 s" in md
    assert compare_rows(a, a)["max_sim_time_gap_s"] == 0.0
    for bad in (-0.1, float("nan"), float("inf")):
        try:
            compare_rows(a, b, sim_time_tolerance=bad)
        except ValueError as err:
            assert "0 or more" in str(err)
        else:
            raise AssertionError(f"tolerance {bad} accepted")


def test_a_slip_is_a_feasibility_violation_in_rows_written_before_it_was_counted():
    from uamcts.agent.metrics import FEASIBILITY_KINDS, feasibility_violations, summarise

    assert "slip" in FEASIBILITY_KINDS and "timeout" not in FEASIBILITY_KINDS
    old = _row(violations=2, feasibility_violations=1, violation_kinds={"slip": 1, "drop": 1})
    assert feasibility_violations(old) == 2
    assert summarise([old])["violations"] == 2
    assert outcome_differences(old, dict(old, feasibility_violations=2)) == {}
