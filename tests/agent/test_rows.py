"""The row schema of results.jsonl (uamcts.agent.rows): what is a row, what is not, and why."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from uamcts.agent.rows import (BACKEND_ERROR, REQUIRED, parse_line, rejection_summary,
                               row_problem, split_lines)

REPO = Path(__file__).resolve().parents[2]


def good_row(**kw):
    """A row as EpisodeResult and the sweep write it (the fields of a real symbolic row)."""
    row = {"task": "T1", "method": "full", "seed": 0, "success": True, "steps": 4,
           "simulations": 120, "violations": 0, "feasibility_violations": 0,
           "violation_kinds": {}, "end_reason": "success", "wall_time_s": 1.5,
           "plan_wall_s": 1.2, "exec_wall_s": 0.01, "sim_time_s": 0.0, "world": "symbolic",
           "layout": "galley", "robot": "Panda", "instruction": "heat the apple",
           "backends": {"prior": "learned"}, "config_hash": "abc123def456",
           "reworded_instruction": None, "code": "0.1.0+abc"}
    row.update(kw)
    return row


def test_the_kept_rows_of_benchmarks_results_are_all_valid():
    files = sorted((REPO / "benchmarks" / "results").rglob("results.jsonl.gz"))
    assert files, "no kept rows found"
    n = 0
    for f in files:
        good, bad = split_lines(gzip.decompress(f.read_bytes()))
        assert bad == [], (f, bad[:3])
        n += len(good)
    assert n > 1000


def test_a_row_with_every_new_optional_field_and_unknown_extras_is_valid():
    row = good_row(goal={"true": ["open(fridge)"], "false": []}, goal_confidence=0.9,
                   goal_correct=True, suite="paraphrase",
                   backend_usage={"prior": {"calls": 10, "backend_calls": 4, "cache_hits": 6,
                                            "fallbacks": 2, "fallback_reasons": {"timeout": 2},
                                            "breaker_open_s": 1.5, "model": "x"},
                                  "scorer": {"calls": 3}},
                   something_new={"a": 1})
    assert row_problem(row) is None
    assert row_problem(good_row(end_reason=BACKEND_ERROR, success=False,
                                error="BackendFallbackError: timeout")) is None
    # an instruction not understood: no goal, so none to be correct
    assert row_problem(good_row(end_reason="not_understood", success=False, goal=None,
                                goal_confidence=0.1, goal_correct=None, grounder=None)) is None
    # rows written before `code` existed, and an integer where a float is usual
    old = good_row(wall_time_s=2)
    del old["code"]
    assert row_problem(old) is None


@pytest.mark.parametrize("change, field", [
    (dict(seed=None), "seed"), (dict(seed="3"), "seed"), (dict(seed=-1), "seed"),
    (dict(seed=True), "seed"), (dict(simulations=-5), "simulations"),
    (dict(steps=2.5), "steps"), (dict(success="yes"), "success"), (dict(success=1), "success"),
    (dict(task=""), "task"), (dict(method=3), "method"), (dict(config_hash=None), "config_hash"),
    (dict(wall_time_s=float("nan")), "wall_time_s"), (dict(wall_time_s=-1.0), "wall_time_s"),
    (dict(sim_time_s=float("inf")), "sim_time_s"), (dict(violation_kinds={"drop": -1}), "violation_kinds"),
    (dict(violation_kinds=[]), "violation_kinds"), (dict(goal="open(fridge)"), "goal"),
    (dict(goal_confidence=float("nan")), "goal_confidence"), (dict(goal_correct="no"), "goal_correct"),
    (dict(backend_usage={"prior": 3}), "backend_usage"),
    (dict(backend_usage={"prior": {"fallbacks": -1}}), "prior.fallbacks"),
    (dict(backend_usage={"prior": {"fallback_reasons": {"timeout": "2"}}}), "prior.fallback_reasons"),
    (dict(suite=1), "suite"), (dict(reworded_instruction=5), "reworded_instruction"),
    (dict(backends="learned"), "backends"),
])
def test_a_missing_or_ill_typed_field_is_named(change, field):
    row = good_row(**change)
    if next(iter(change.values())) is None and field in REQUIRED:
        del row[field]
    problem = row_problem(row)
    assert problem is not None and field in problem, problem


def test_a_row_without_each_required_field_is_refused():
    for name in REQUIRED:
        row = good_row()
        del row[name]
        assert row_problem(row) == f"{name}: missing"


@pytest.mark.parametrize("line, reason", [
    (b"\n", "blank line"), (b"   \r\n", "blank line"), (b"{not json}\n", "not JSON"),
    (b'[1, 2]\n', "not a JSON object"), (b'"text"\n', "not a JSON object"),
    (b"\xff\xfe{}\n", "not UTF-8"),
])
def test_lines_that_are_no_row(line, reason):
    row, why = parse_line(line)
    assert row is None and reason in why


def test_nan_and_infinity_are_no_json():
    text = json.dumps(good_row()).replace('"wall_time_s": 1.5', '"wall_time_s": NaN')
    assert "NaN" in text
    row, why = parse_line(text.encode())
    assert row is None and "NaN" in why
    row, why = parse_line(json.dumps(good_row(plan_wall_s=float("inf"))).encode())
    assert row is None and "Infinity" in why


def test_split_lines_keeps_every_valid_row_wherever_it_stands():
    a, b, c = (json.dumps(good_row(seed=s)).encode() + b"\n" for s in (0, 1, 2))
    data = b"\n" + a + b"garbage\n" + b + json.dumps({"task": "T1"}).encode() + b"\n" + c
    good, bad = split_lines(data)
    assert [r["seed"] for r, _ in good] == [0, 1, 2]
    assert b"".join(line for _, line in good) == a + b + c
    assert [(r.line_no, r.line) for r in bad] == [(1, ""), (3, "garbage"), (5, '{"task": "T1"}')]
    assert bad[2].reason == "method: missing"
    summary = rejection_summary(bad)
    assert summary.startswith("3 unreadable or invalid lines (line 1: blank line; line 3: not JSON")


def test_a_torn_last_line_is_rejected_and_a_whole_one_without_newline_kept():
    a = json.dumps(good_row(seed=0)).encode() + b"\n"
    whole = json.dumps(good_row(seed=1)).encode()
    good, bad = split_lines(a + whole[: len(whole) // 2])
    assert [r["seed"] for r, _ in good] == [0] and len(bad) == 1
    assert bad[0].reason.startswith("torn last line") and bad[0].line_no == 2
    good, bad = split_lines(a + whole)
    assert [r["seed"] for r, _ in good] == [0, 1] and bad == []
    assert good[1][1] == whole + b"\n"  # given its newline back, so appends stay line-aligned


def test_a_rejected_line_keeps_its_bytes():
    good, bad = split_lines(b"\xff\xfegarbage\n")
    assert not good and bad[0].line.encode("utf-8", "surrogateescape") == b"\xff\xfegarbage"
    json.dumps(bad[0].to_dict())  # storable as it is
    assert rejection_summary(bad * 5).endswith("; and 2 more)")
