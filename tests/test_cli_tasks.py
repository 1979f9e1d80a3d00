"""`uamcts tasks` through the CLI entry point."""

import json

from uamcts.cli import main


def test_tasks_json(capsys):
    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["id"] for r in rows] == ["T1", "T2", "T3", "T4", "T5"]
    for r in rows:
        assert set(r) == {"id", "instruction", "optimal_length"}
        assert 15 <= r["optimal_length"] <= 25 and r["instruction"]


def test_tasks_text_with_layout_and_plan(capsys):
    assert main(["tasks", "--layout", "island", "--task", "T2", "--plan"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("T2") and "slice(bread)" in out[1]


def test_bad_layout_exits_2_with_one_line(capsys):
    assert main(["tasks", "--layout", "moon_base"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown layout 'moon_base'" in err[0] and "galley" in err[0]


def test_unknown_task_exits_2(capsys):
    assert main(["tasks", "--task", "T9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown task 'T9'" in err[0]


def test_a_reader_that_goes_away_gets_no_traceback():
    """``uamcts tasks | head -1``: the pipe closes before the output is written; the command
    ends quietly with 0 instead of a BrokenPipeError traceback."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "uamcts.cli", "tasks", "--plan"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )
    proc.stdout.close()  # no reader: every write fails with EPIPE
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipeError" not in err
