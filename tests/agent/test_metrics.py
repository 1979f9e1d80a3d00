"""Table I's metrics: Wilson interval, and what summarise / table count."""

from __future__ import annotations

import math

import pytest

from uamcts.agent.metrics import (mcnemar_exact_p, ordering_pairs, paired_success, summarise, table,
                                  wilson_interval)


@pytest.mark.parametrize("k, n, lo, hi", [
    # reference values of the 95% Wilson score interval (z = 1.96)
    (0, 10, 0.0, 0.2775),
    (1, 10, 0.0179, 0.4042),
    (5, 10, 0.2366, 0.7634),
    (9, 10, 0.5958, 0.9821),
    (10, 10, 0.7225, 1.0),
    (0, 1, 0.0, 0.7935),
    (50, 100, 0.4038, 0.5962),
    (8, 20, 0.2188, 0.6134),
])
def test_wilson_known_values(k, n, lo, hi):
    a, b = wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-4) and b == pytest.approx(hi, abs=1e-4)
    assert 0.0 <= a <= b <= 1.0


def test_wilson_of_no_episodes():
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_wilson_contains_the_point_estimate_away_from_the_edges():
    for n in range(1, 121):
        for k in range(1, n):
            lo, hi = wilson_interval(k, n)
            assert lo <= k / n <= hi, (k, n)


def test_wilson_contains_the_point_estimate_at_the_edges():
    bad = [(k, n) for n in range(1, 121) for k in (0, n)
           if not wilson_interval(k, n)[0] <= k / n <= wilson_interval(k, n)[1]]
    assert bad == []  # e.g. (4, 4), (10, 10), (14, 14), (0, 69)


@pytest.mark.parametrize("k, n", [(0, 7), (3, 7), (2, 9), (13, 40)])
def test_wilson_is_symmetric(k, n):
    lo, hi = wilson_interval(k, n)
    lo2, hi2 = wilson_interval(n - k, n)
    assert lo == pytest.approx(1 - hi2) and hi == pytest.approx(1 - lo2)


def test_wilson_narrows_with_n():
    widths = [b - a for a, b in (wilson_interval(n // 2, n) for n in (10, 40, 160))]
    assert widths[0] > widths[1] > widths[2]


def _row(task="T1", method="full", success=False, steps=10, simulations=100, fv=0, wall=1.0,
         seed=0):
    return {"task": task, "method": method, "seed": seed, "success": success, "steps": steps,
            "simulations": simulations, "feasibility_violations": fv, "wall_time_s": wall}


def test_summarise_definitions():
    rows = [_row(success=True, steps=10, simulations=100, fv=1, wall=2.0),
            _row(success=True, steps=20, simulations=300, fv=0, wall=4.0),
            _row(success=False, steps=30, simulations=5000, fv=5, wall=6.0)]
    s = summarise(rows)
    assert s["episodes"] == 3 and s["successes"] == 2
    assert s["success_rate"] == pytest.approx(2 / 3)
    assert s["success_ci95"] == pytest.approx(list(wilson_interval(2, 3)))
    # efficiency: only successful episodes count (the failed one's 5000 simulations do not)
    assert s["simulations_per_success"] == pytest.approx(200.0)
    # the search's cost per episode counts every episode, the failed one's 5000 too
    assert s["simulations_per_episode"] == pytest.approx(5400 / 3)
    # violations: pooled over primitives, not averaged per episode
    assert s["violations"] == 6 and s["primitives"] == 60
    assert s["violation_rate"] == pytest.approx(6 / 60)
    assert s["steps_mean"] == pytest.approx(20.0)
    assert s["wall_time_s_mean"] == pytest.approx(4.0)


def test_summarise_pooled_not_mean_of_ratios():
    # a mean of per-episode ratios would be (1/1 + 0/99) / 2 = 0.5
    s = summarise([_row(steps=1, fv=1), _row(steps=99, fv=0)])
    assert s["violation_rate"] == pytest.approx(0.01)


def test_summarise_without_successes_or_rows():
    s = summarise([_row(success=False), _row(success=False)])
    assert s["successes"] == 0 and s["success_rate"] == 0.0
    assert math.isnan(s["simulations_per_success"])
    assert s["simulations_per_episode"] == 100.0  # what a method that never succeeds spent
    e = summarise([])
    assert math.isnan(e["simulations_per_episode"])
    assert e["episodes"] == 0 and e["success_ci95"] == [0.0, 1.0]
    assert math.isnan(e["success_rate"]) and math.isnan(e["simulations_per_success"])
    assert e["violation_rate"] == 0.0 and e["primitives"] == 0


def test_summarise_accepts_float_counts():
    # counts written by another tool may come back from JSON as floats
    s = summarise([_row(success=True, steps=4.0, simulations=40.0, fv=1.0)])
    assert s["primitives"] == 4 and s["simulations_per_success"] == 40.0


def test_table_cells_and_average():
    rows = [
        # T1: 1 of 2 succeeds with 100 simulations; 1 violation in 20 primitives
        _row("T1", "full", True, steps=10, simulations=100, fv=1),
        _row("T1", "full", False, steps=10, simulations=900, fv=0),
        # T2: 2 of 2 succeed with 300 and 500 simulations; 0 violations in 80 primitives
        _row("T2", "full", True, steps=40, simulations=300, fv=0),
        _row("T2", "full", True, steps=40, simulations=500, fv=0),
        # another method and a task outside the table: never mixed in
        _row("T1", "wm", False, steps=50, simulations=50, fv=9),
        _row("T3", "full", True, steps=1, simulations=1, fv=1),
    ]
    t = table(rows, ["T1", "T2"], ["full", "wm"])
    assert set(t) == {"full", "wm"} and set(t["full"]) == {"T1", "T2", "avg"}
    f = t["full"]
    assert f["T1"]["success_rate"] == 0.5 and f["T1"]["simulations_per_success"] == 100
    assert f["T2"]["success_rate"] == 1.0 and f["T2"]["simulations_per_success"] == 400
    avg = f["avg"]
    assert avg["episodes"] == 4 and avg["successes"] == 3
    assert avg["success_rate"] == pytest.approx(0.75)             # mean of 0.5 and 1.0
    assert avg["simulations_per_success"] == pytest.approx(250)   # mean of 100 and 400
    assert avg["violation_rate"] == pytest.approx(1 / 100)        # pooled: 1 in 100 primitives
    assert avg["simulations_per_episode"] == pytest.approx(1800 / 4)  # pooled over the episodes
    w = t["wm"]
    assert w["T1"]["episodes"] == 1 and w["T2"]["episodes"] == 0
    assert w["avg"]["success_rate"] == 0.0  # averaged over the tasks that have episodes
    assert math.isnan(w["avg"]["simulations_per_success"])
    assert w["avg"]["violation_rate"] == pytest.approx(9 / 50)


def test_table_average_efficiency_skips_tasks_without_success():
    rows = [_row("T1", success=True, simulations=100), _row("T2", success=False, simulations=7)]
    avg = table(rows, ["T1", "T2"], ["full"])["full"]["avg"]
    assert avg["simulations_per_success"] == 100 and avg["success_rate"] == 0.5


def test_table_of_nothing():
    t = table([], ["T1"], ["full"])
    assert t["full"]["T1"]["episodes"] == 0
    assert math.isnan(t["full"]["avg"]["success_rate"])


# -- paired success -------------------------------------------------------------------------
@pytest.mark.parametrize("only_a, only_b, p", [
    (17, 4, 2 * (1 + 21 + 210 + 1330 + 5985) / 2 ** 21),  # 0.0072
    (9, 0, 2 / 2 ** 9),
    (0, 9, 2 / 2 ** 9),
    (5, 5, 1.0),
    (0, 0, 1.0),
    (1, 0, 1.0),
])
def test_mcnemar_exact_known_values(only_a, only_b, p):
    assert math.isclose(mcnemar_exact_p(only_a, only_b), p, rel_tol=1e-12)


def _ep(method, task, seed, success, reworded=None):
    return {"method": method, "task": task, "seed": seed, "success": success,
            "reworded_instruction": reworded}


def test_paired_success_counts_the_episodes_both_methods_ran():
    rows = [_ep("full", "T1", 0, True), _ep("wm+llm", "T1", 0, False),   # only full
            _ep("full", "T1", 1, True), _ep("wm+llm", "T1", 1, True),    # both
            _ep("full", "T2", 0, False), _ep("wm+llm", "T2", 0, True),   # only wm+llm
            _ep("full", "T2", 1, False), _ep("wm+llm", "T2", 1, False),  # neither
            _ep("full", "T3", 0, True),                                  # unpaired
            _ep("full", "T1", 0, True, "reworded"),                      # another instruction
            _ep("wm+llm", "T1", 0, True, "reworded")]
    ps = paired_success(rows, "full", "wm+llm")
    assert ps == {"pairs": 5, "both": 2, "neither": 1, "only_a": 1, "only_b": 1, "p": 1.0}
    assert paired_success(rows, "wm+llm", "full")["only_a"] == 1


def test_ordering_pairs_are_the_papers_comparisons_among_the_methods_run():
    rows = [_ep(m, "T1", s, m != "wm") for m in ("wm", "wm+vlm", "wm+llm", "full") for s in range(3)]
    all4 = ordering_pairs(rows, ["wm", "wm+vlm", "wm+llm", "full"])
    assert list(all4) == ["full vs wm+llm", "full vs wm+vlm", "wm+llm vs wm", "wm+vlm vs wm"]
    assert all4["wm+llm vs wm"]["only_a"] == 3 and all4["full vs wm+llm"]["both"] == 3
    assert list(ordering_pairs(rows, ["wm+llm", "full"])) == ["full vs wm+llm"]
    assert ordering_pairs(rows, ["full"]) == {}


def test_fallback_table_counts_episodes_fallbacks_reasons_and_backend_errors():
    from uamcts.agent.metrics import episode_fallbacks, fallback_table

    def row(task, method, usage=None, end="success"):
        r = {"task": task, "method": method, "seed": 0, "success": end == "success",
             "end_reason": end}
        if usage is not None:
            r["backend_usage"] = usage
        return r

    rows = [row("T1", "full", {"prior": {"fallbacks": 3, "fallback_reasons": {"timeout": 2,
                                                                               "bad_json": 1}}}),
            row("T1", "full", {"prior": {"fallbacks": 1, "fallback_reasons": {"timeout": 1}},
                               "scorer": {"fallbacks": 2}}),
            row("T2", "full", {"prior": {"fallbacks": 0, "fallback_reasons": {}}}),
            row("T2", "full", end="backend_error"),
            row("T1", "wm")]
    assert episode_fallbacks(rows[1]) == {"prior": {"timeout": 1}, "scorer": {"unspecified": 2}}
    assert episode_fallbacks(rows[2]) == {} and episode_fallbacks(rows[4]) == {}
    fb = fallback_table(rows, ["T1", "T2"], ["wm", "full"])
    full = fb["full"]
    assert (full["episodes"], full["fell_back"], full["fallbacks"], full["backend_errors"]) == (4, 2, 6, 1)
    assert full["reasons"] == {"prior": {"timeout": 3, "bad_json": 1}, "scorer": {"unspecified": 2}}
    assert full["tasks"]["T1"]["fell_back"] == 2 and full["tasks"]["T2"]["fell_back"] == 0
    assert full["tasks"]["T2"]["backend_errors"] == 1
    assert fb["wm"] == {"episodes": 1, "fell_back": 0, "fallbacks": 0, "reasons": {},
                        "backend_errors": 0,
                        "tasks": {"T1": {"episodes": 1, "fell_back": 0, "fallbacks": 0,
                                         "reasons": {}, "backend_errors": 0},
                                  "T2": {"episodes": 0, "fell_back": 0, "fallbacks": 0,
                                         "reasons": {}, "backend_errors": 0}}}
