"""The instruction on the command line: `uamcts ground`, `plan --instruction` without a task
(self-judged or with --goal), refusal before any episode, --force, the goal in every row."""

from __future__ import annotations

import json

import pytest

from uamcts.cli import main

SMALL = ["--world", "symbolic", "--simulations", "8", "--max-steps", "3"]


def _err(capsys):
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cap.err, cap.err
    return lines[0]


def test_ground_prints_the_goal(capsys):
    assert main(["ground", "Put a clean mug in the microwave. Don't leave the fridge open."]) == 0
    out = capsys.readouterr().out
    assert "clean(mug), in(mug,microwave), not open(fridge)" in out
    assert "the mug is clean and in the microwave" in out


def test_ground_json(capsys):
    assert main(["ground", "--json", "throw the apple away"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["understood"] and d["goal"]["true"] == ["in(apple,trash_can)"]
    assert d["u_goal"] == pytest.approx(1 - d["confidence"])


@pytest.mark.parametrize("text", ["xyzzy", "fly to the moon", "put the fridge in the mug",
                                  "heat the knife"])
def test_ground_refuses_with_exit_2_and_one_line(capsys, text):
    assert main(["ground", text]) == 2
    line = _err(capsys)
    assert "not understood" in line and repr(text) in line


def test_ground_json_refusal_exits_2_with_the_nearest(capsys):
    assert main(["ground", "--json", "put the aple in the frige"]) == 2
    d = json.loads(capsys.readouterr().out)
    assert not d["understood"] and d["nearest"]


def test_ground_on_the_first_observation(capsys):
    assert main(["ground", "--json", "--task", "T1", "--seed", "0",
                 "put everything in the sink basin on the counter beside the sink"]) == 0
    d = json.loads(capsys.readouterr().out)
    # T1's kitchen starts with the dirty bowl and cup in the basin
    assert set(d["goal"]["true"]) == {"on(bowl,counter_sink)", "on(cup,counter_sink)"}


def test_plan_refuses_what_it_does_not_understand_before_the_episode(capsys, monkeypatch):
    import uamcts.agent as agent_module

    def boom(*a, **k):
        raise AssertionError("an episode started")

    monkeypatch.setattr(agent_module, "Agent", boom)
    assert main(["plan", "--task", "T1", *SMALL, "--instruction", "fly to the moon"]) == 2
    assert "not understood" in _err(capsys)
    assert main(["plan", *SMALL, "--instruction", "xyzzy"]) == 2
    assert "not understood" in _err(capsys)


def test_plan_force_plans_anyway(capsys):
    assert main(["plan", "--task", "T1", *SMALL, "--instruction", "fly to the moon", "--force",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["end_reason"] == "not_understood" and d["steps"] == 0 and d["goal"] is None


def test_plan_a_wrong_reading_is_judged_by_the_task(capsys):
    assert main(["plan", "--task", "T1", *SMALL, "--instruction", "Put the apple in the fridge",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["goal"]["true"] == ["in(apple,fridge)"] and d["goal_correct"] is False
    assert d["judged"] == "task" and not d["success"]


def test_plan_an_instruction_without_a_task_is_self_judged(capsys):
    assert main(["plan", "--world", "symbolic", "--instruction",
                 "Put the apple in the fridge and the mug on the dining table", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["judged"] == "self-judged" and d["task"] == "instruction"
    assert d["goal_correct"] is True and d["success"], d["end_reason"]


def test_plan_with_goal_judges_by_the_given_goal(capsys):
    # the text says the table, the referee's goal says the counter: the agent plans the table,
    # reaches it and believes it is done; the referee disagrees
    assert main(["plan", "--world", "symbolic", "--instruction", "Put the apple on the dining table",
                 "--goal", "on(apple,counter_sink)", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["judged"] == "--goal" and d["goal_correct"] is False
    assert not d["success"] and d["end_reason"] == "believed_done"


@pytest.mark.parametrize("argv, needle", [
    (["--goal", "in(apple,fridge)"], "--goal needs an --instruction"),
    (["--task", "T1", "--goal", "in(apple,fridge)", "--instruction", "x y"], "a --task has its own goal"),
    (["--instruction", "put the apple in the fridge", "--goal", "in(apple,moon)"], "unknown fact"),
    (["--instruction", "put the apple in the fridge", "--goal", ""], "empty"),
    (["--grounder", "nope"], "unknown grounder 'nope'"),
    (["--grounder-options", '{"threshold": 7}'], "threshold"),
    (["--grounder-options", '{"thresh": 0.5}'], "thresh"),
    (["--task", "unseen/NOPE"], "NOPE"),
])
def test_plan_bad_language_arguments(capsys, argv, needle):
    assert main(["plan", *SMALL, *argv]) == 2
    assert needle in _err(capsys)


def test_tasks_lists_a_suite(capsys):
    assert main(["tasks", "--suite", "unseen", "--task", "U01", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["id"] == "unseen/U01" and row["goal"] and len(row["rewordings"]) >= 3
    assert 20 <= row["optimal_length"] <= 40


def test_eval_runs_a_suite_and_reports_the_goals_understood(tmp_path, capsys):
    out = tmp_path / "s"
    assert main(["eval", "--world", "symbolic", "--simulations", "8", "--max-steps", "3",
                 "--suite", "unseen", "--tasks", "U01", "--methods", "wm+llm", "--seeds", "0",
                 "--workers", "1", "--no-progress", "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["grounding"]["wm+llm"] == {"episodes": 1, "correct": 1, "wrong": 0, "none": 0,
                                        "accuracy": 1.0}
    row = json.loads((out / "results.jsonl").read_text().splitlines()[0])
    assert row["task"] == "unseen/U01" and row["suite"] == "unseen" and row["goal_correct"]
    assert "Goals understood: 1 of 1 episodes read the true goal" in (out / "table.md").read_text()


def test_eval_refuses_a_rewording_it_does_not_understand(tmp_path, capsys):
    rw = tmp_path / "rw.json"
    rw.write_text(json.dumps({"T1": "fly the mug to the moon"}))
    assert main(["eval", *SMALL, "--tasks", "T1", "--methods", "wm", "--seeds", "0", "--workers",
                 "1", "--no-progress", "--reworded", str(rw), "--out", str(tmp_path / "e")]) == 2
    assert "not understood" in _err(capsys)
    assert not (tmp_path / "e" / "results.jsonl").exists()
