"""`uamcts plan`, `uamcts eval` and `uamcts demo` through the CLI entry point (symbolic world,
tiny budgets; the physics demo is slow)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from uamcts.cli import main

SMALL = ["--world", "symbolic", "--simulations", "8", "--max-steps", "3"]
EVAL_FILES = {"results.jsonl", "table.md", "table.csv", "success.png", "efficiency.png",
              "violations.png", "config.json", "invocations.jsonl", "episodes"}


def _one_error_line(capsys, *needles):
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1, cap.err
    for n in needles:
        assert n in err[0], err[0]
    return err[0], cap.out


def _png(path):
    from PIL import Image

    with Image.open(path) as im:
        im.verify()
        return im.format == "PNG"


# -- plan -----------------------------------------------------------------------------------
def test_plan_json(capsys):
    assert main(["plan", "--task", "T2", "--seed", "1", *SMALL, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("success", "steps", "simulations", "violations", "wall_time_s"):
        assert k in out, k
    assert isinstance(out["success"], bool) and 1 <= out["steps"] <= 3
    assert out["task"] == "T2" and out["seed"] == 1 and out["method"] == "full"
    assert out["world"] == "symbolic" and "trace" not in out
    assert out["simulations"] <= 3 * 8


def test_plan_trace_and_out_file(tmp_path, capsys):
    f = tmp_path / "trace.jsonl"
    assert main(["plan", "--task", "T3", "--method", "wm", *SMALL, "--json", "--trace",
                 "--out", str(f)]) == 0
    out = json.loads(capsys.readouterr().out)
    lines = [json.loads(line) for line in f.read_text().splitlines()]
    assert len(lines) == out["steps"] == len(out["trace"])
    assert [line["action_name"] for line in lines] == [s["action_name"] for s in out["trace"]]
    assert out["backends"]["world"] == "symbolic" and "prior" not in out["backends"]


def test_plan_text(capsys):
    assert main(["plan", "--task", "T2", "--method", "wm", *SMALL]) == 0
    out = capsys.readouterr().out.splitlines()
    # the default grounder: the rules, sure of T2's own text, answer for the cascade
    assert out[0].startswith("understood (cascade:rules, confidence 1.00): in(bread_slice,fridge), tidy")
    assert out[1].lstrip().startswith("1. ")
    summary = next(line for line in out if line.startswith("T2 seed 0 [wm, symbolic]"))
    assert "simulations" in summary and "feasibility violations" in summary
    assert out[-1].lstrip().startswith("backends:")


def test_plan_instruction(capsys):
    text = "heat the bread in the microwave"
    assert main(["plan", "--task", "T2", *SMALL, "--instruction", text, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["instruction"] == text and out["task"] == "T2"


def test_plan_empty_instruction_exits_2(capsys):
    assert main(["plan", *SMALL, "--instruction", "  "]) == 2
    _one_error_line(capsys, "--instruction")


@pytest.mark.parametrize("flag, value, needle", [
    ("--method", "wm+magic", "unknown method 'wm+magic'"),
    ("--world", "moon", "unknown world 'moon'"),
    ("--layout", "mansion", "unknown layout 'mansion'"),
    ("--robot", "R2D2", "unknown robot 'R2D2'"),
    ("--scorer", "crystal_ball", "unknown scorer 'crystal_ball'"),
    ("--prior", "horoscope", "unknown prior 'horoscope'"),
    ("--task", "T9", "unknown task 'T9'"),
    ("--planner", "{oops", "--planner must be a JSON object"),
    ("--planner", '{"bogus": 1}', "unknown planner config field 'bogus'"),
    ("--simulations", "0", "num_simulations must be >= 1"),
    ("--prior-options", "[1]", "--prior-options must be a JSON object"),
    ("--prior-options", '{"tempreature": 2}', "unknown option 'tempreature' for the prior 'learned'; valid: "),
    ("--scorer-options", '{"nosie": 1}', "unknown option 'nosie' for the scorer 'learned'"),
])
def test_plan_bad_values_exit_2_with_one_line(flag, value, needle, capsys):
    argv = ["plan", *SMALL, flag, value]
    assert main(argv) == 2
    line, out = _one_error_line(capsys, "uamcts plan: error:", needle)
    assert out == ""


def test_plan_prior_options_reach_the_prior(capsys):
    # a prior mixed all the way with uniform has the entropy of uniform: u_pi is 1 (normalised)
    assert main(["plan", "--task", "T2", *SMALL, "--prior-options", '{"mix": 1.0}', "--json", "--trace"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trace"][0]["u_pi"] == pytest.approx(1.0)
    assert main(["plan", "--task", "T2", *SMALL, "--json", "--trace"]) == 0
    assert json.loads(capsys.readouterr().out)["trace"][0]["u_pi"] < 0.9


def test_eval_bad_prior_option_exits_2_before_any_episode(tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "full", "--episodes", "1", "--workers", "1",
                 "--no-progress", "--out", str(out), "--prior-options", '{"mixx": 0.5}']) == 2
    _one_error_line(capsys, "unknown option 'mixx'")
    assert not (out / "results.jsonl").exists()


def test_plan_missing_world_model_exits_2_before_any_episode(tmp_path, capsys):
    assert main(["plan", *SMALL, "--world-model", str(tmp_path / "nope.safetensors")]) == 2
    _line, out = _one_error_line(capsys, "does not exist")
    assert out == ""  # no step was printed


# -- eval -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "sweep"
    rc = main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm,full", "--episodes", "2",
               "--workers", "1", "--no-progress", "--out", str(out)])
    assert rc == 0
    return out


def test_eval_writes_every_file(sweep_dir):
    assert EVAL_FILES <= {p.name for p in sweep_dir.iterdir()}
    rows = [json.loads(line) for line in (sweep_dir / "results.jsonl").read_text().splitlines()]
    assert sorted((r["method"], r["seed"]) for r in rows) == [
        ("full", 0), ("full", 1), ("wm", 0), ("wm", 1)]
    assert {r["task"] for r in rows} == {"T2"} and {r["world"] for r in rows} == {"symbolic"}
    assert sorted(p.name for p in (sweep_dir / "episodes").glob("*.jsonl")) == [
        "T2_full_0.jsonl", "T2_full_1.jsonl", "T2_wm_0.jsonl", "T2_wm_1.jsonl"]
    for name in ("success.png", "efficiency.png", "violations.png"):
        assert _png(sweep_dir / name)
    md = (sweep_dir / "table.md").read_text()
    assert md.startswith("# Table I reproduction")
    assert "| method | T2 | average |" in md and "| wm |" in md and "| full |" in md
    table = list(csv.DictReader((sweep_dir / "table.csv").open()))
    assert [(r["method"], r["task"]) for r in table] == [
        ("wm", "T2"), ("wm", "avg"), ("full", "T2"), ("full", "avg")]
    assert all(r["episodes"] == "2" for r in table)
    cfg = json.loads((sweep_dir / "config.json").read_text())
    assert cfg["tasks"] == ["T2"] and cfg["methods"] == ["wm", "full"] and cfg["seeds"] == [0, 1]
    assert cfg["workers"] == 1 and cfg["ray"] is None
    assert cfg["agent"]["full"]["world"] == "symbolic"
    assert {r["config_hash"] for r in rows if r["method"] == "wm"} == {cfg["config_hash"]["wm"]}


def test_eval_rerun_resumes(sweep_dir, capsys):
    before = (sweep_dir / "results.jsonl").read_bytes()
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm,full", "--episodes", "2",
                 "--workers", "1", "--no-progress", "--out", str(sweep_dir), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["ran"] == 0 and s["skipped"] == 4
    assert s["table"]["wm"]["T2"]["episodes"] == 2
    assert (sweep_dir / "results.jsonl").read_bytes() == before
    assert "Episodes run now: 0, resumed: 4" in (sweep_dir / "table.md").read_text()


def test_eval_json_is_strict_json(sweep_dir, capsys):
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm,full", "--episodes", "2",
                 "--workers", "1", "--no-progress", "--out", str(sweep_dir), "--json"]) == 0

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    json.loads(capsys.readouterr().out, parse_constant=refuse)


def test_eval_records_its_command(sweep_dir):
    cfg = json.loads((sweep_dir / "config.json").read_text())
    assert "--tasks T2" in cfg["command"] and "--methods wm,full" in cfg["command"]


def test_eval_records_the_code_of_every_episode_and_invocation(sweep_dir):
    from uamcts.provenance import code_label, code_version

    rows = [json.loads(line) for line in (sweep_dir / "results.jsonl").read_text().splitlines()]
    assert {r["code"] for r in rows} == {code_label()}
    cfg = json.loads((sweep_dir / "config.json").read_text())
    assert cfg["code"] == code_version()
    runs = [json.loads(line) for line in (sweep_dir / "invocations.jsonl").read_text().splitlines()]
    assert runs and all(r["code"] == code_version() and "--tasks T2" in r["command"] for r in runs)
    assert f"Code: {code_label()} (4 episodes)" in (sweep_dir / "table.md").read_text()


# -- report ---------------------------------------------------------------------------------
def _copy(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    return dst


def test_report_renders_a_stopped_sweep_and_names_what_is_missing(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "stopped")
    lines = (d / "results.jsonl").read_text().splitlines(keepends=True)
    kept = [line for line in lines if json.loads(line)["method"] != "full"
            or json.loads(line)["seed"] != 1]
    # a sweep killed in the middle of a line: the report reads past it and leaves the file alone
    (d / "results.jsonl").write_text("".join(kept) + '{"task": "T2", "meth')
    before = (d / "results.jsonl").read_bytes()
    for name in ("table.md", "table.csv", "success.png"):
        (d / name).unlink()
    assert main(["report", str(d), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["finished"] == 3 and s["planned"] == 4 and s["missing"] == ["T2_full_1"]
    assert s["table"]["full"]["T2"]["episodes"] == 1 and s["table"]["wm"]["T2"]["episodes"] == 2
    md = (d / "table.md").read_text()
    assert "3 of 4 planned episodes finished, 1 missing" in md and "| full |" in md
    assert (d / "table.csv").exists() and _png(d / "success.png")
    assert (d / "results.jsonl").read_bytes() == before


def test_report_of_a_finished_sweep_gives_the_eval_table(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "done")
    assert main(["report", str(d), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["finished"] == 4 and s["missing"] == []
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm,full", "--episodes", "2",
                 "--workers", "1", "--no-progress", "--out", str(d), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["table"] == s["table"]


@pytest.mark.parametrize("make, needle", [
    (lambda d: None, "no results.jsonl"),
    (lambda d: (d.mkdir(), (d / "results.jsonl").write_text("")), "no finished episode"),
    (lambda d: (d.mkdir(), (d / "results.jsonl").write_text(""), (d / "config.json").write_text("{")),
     "config.json: not readable JSON"),
])
def test_report_of_a_directory_that_is_no_sweep_exits_2(make, needle, tmp_path, capsys):
    d = tmp_path / "nothing"
    make(d)
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


# -- compare --------------------------------------------------------------------------------
def test_compare_a_sweep_with_its_copy_finds_every_episode_the_same(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "copy")
    assert main(["compare", str(sweep_dir), str(d), "--json", "--fail-on-difference"]) == 0

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    # strict JSON: wm never succeeds here, and its efficiency is null, not NaN
    s = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert s["methods"]["wm"]["a"]["simulations_per_success"] is None
    assert s["matched"] == 4 and s["same"] == 4 and s["different"] == 0
    assert set(s["methods"]) == {"wm", "full"}
    assert main(["compare", str(sweep_dir), str(d), "--out", str(tmp_path / "cmp.md")]) == 0
    out = capsys.readouterr().out
    assert "4 episodes matched: **every matched episode the same**" in out
    assert (tmp_path / "cmp.md").read_text() == out


def test_compare_names_a_changed_episode_and_fails_when_asked(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "changed")
    rows = [json.loads(line) for line in (d / "results.jsonl").read_text().splitlines()]
    rows[0]["simulations"] += 1
    (d / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows[:-1]))
    assert main(["compare", str(sweep_dir), str(d)]) == 0  # a report, not a test, by default
    out = capsys.readouterr().out
    first = f"{rows[0]['task']} {rows[0]['method']} s{rows[0]['seed']} symbolic"
    assert "1 of 3 matched episodes differ" in out and f"- {first}: simulations:" in out
    last = rows[-1]
    assert f"Only in {sweep_dir}: 1 ({last['task']} {last['method']} s{last['seed']} symbolic)" in out
    assert main(["compare", str(sweep_dir), str(d), "--fail-on-difference"]) == 1


def test_compare_with_a_sim_time_tolerance(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "other_cpu")
    rows = [json.loads(line) for line in (d / "results.jsonl").read_text().splitlines()]
    rows[0]["sim_time_s"] += 0.3
    (d / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert main(["compare", str(sweep_dir), str(d), "--fail-on-difference"]) == 1
    capsys.readouterr()
    assert main(["compare", str(sweep_dir), str(d), "--fail-on-difference", "--json",
                 "--sim-time-tolerance", "0.5"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["same"] == 4 and s["sim_time_tolerance_s"] == 0.5
    assert abs(s["max_sim_time_gap_s"] - 0.3) < 1e-9
    for bad in ("-1", "nan", "inf"):
        assert main(["compare", str(sweep_dir), str(d), "--sim-time-tolerance", bad]) == 2
        captured = capsys.readouterr()
        assert "--sim-time-tolerance must be a finite number" in captured.err and captured.out == ""


def test_compare_reads_the_gzipped_rows_benchmarks_results_keeps(sweep_dir, tmp_path, capsys):
    import gzip

    d = tmp_path / "kept"
    d.mkdir()
    (d / "results.jsonl.gz").write_bytes(gzip.compress((sweep_dir / "results.jsonl").read_bytes()))
    assert main(["compare", str(d), str(sweep_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["same"] == 4


@pytest.mark.parametrize("make, needle", [
    (lambda d: None, "no results.jsonl (or results.jsonl.gz) here"),
    (lambda d: (d.mkdir(), (d / "results.jsonl").write_text("")), "holds no finished episode"),
    (lambda d: (d.mkdir(), (d / "results.jsonl.gz").write_bytes(b"not gzip")), "not a readable gzip"),
])
def test_compare_with_a_directory_that_is_no_sweep_exits_2(make, needle, sweep_dir, tmp_path, capsys):
    d = tmp_path / "nothing"
    make(d)
    assert main(["compare", str(sweep_dir), str(d)]) == 2
    captured = capsys.readouterr()
    assert needle in captured.err and len(captured.err.strip().splitlines()) == 1
    assert captured.out == ""


# -- trend --------------------------------------------------------------------------------
def _with_mix(src: Path, dst: Path, mix: float) -> Path:
    d = _copy(src, dst)
    config = json.loads((d / "config.json").read_text())
    for agent in config["agent"].values():
        agent["prior_options"] = {"mix": mix}
    (d / "config.json").write_text(json.dumps(config))
    return d


def test_trend_puts_sweeps_side_by_side_by_a_setting(sweep_dir, tmp_path, capsys):
    weak = _with_mix(sweep_dir, tmp_path / "weak", 0.96)
    out = tmp_path / "trend"
    assert main(["trend", str(weak), str(sweep_dir), "--by", "prior_options.mix", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "# Success against `prior_options.mix`" in text
    assert text.index("| default |") < text.index("| 0.96 |")  # the default first
    assert {p.name for p in out.iterdir()} == {"trend.md", "trend.json", "trend.png"}
    assert main(["trend", str(weak), str(sweep_dir), "--by", "prior_options.mix", "--json",
                 "--methods", "full"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["values"] == ["default", 0.96] and s["methods"] == ["full"]
    assert s["points"][1]["methods"]["full"]["episodes"] == 2


def test_trend_refuses_two_sweeps_at_one_value_a_sweep_without_config_and_unknown_methods(
        sweep_dir, tmp_path, capsys):
    twin = _copy(sweep_dir, tmp_path / "twin")
    assert main(["trend", str(sweep_dir), str(twin), "--by", "prior_options.mix"]) == 2
    _one_error_line(capsys, "two sweeps have the same value", "one sweep per value")
    bare = _copy(sweep_dir, tmp_path / "bare")
    (bare / "config.json").unlink()
    assert main(["trend", str(bare), "--by", "prior_options.mix"]) == 2
    _one_error_line(capsys, "cannot read the sweep's configuration")
    assert main(["trend", str(sweep_dir), "--by", "prior_options.mix", "--methods", "wm,best"]) == 2
    _one_error_line(capsys, "best")


def test_eval_seeds_and_reworded(tmp_path, capsys):
    rw = tmp_path / "reworded.json"
    rw.write_text(json.dumps({"T2": "put a slice of bread in the fridge, cold"}))
    out = tmp_path / "rw"
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm", "--seeds", "3,5",
                 "--workers", "1", "--no-progress", "--reworded", str(rw), "--out", str(out),
                 "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["ran"] == 4 and s["table"]["wm"]["T2"]["episodes"] == 2
    assert s["reworded_table"]["wm"]["T2"]["episodes"] == 2
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert sorted((r["seed"], bool(r["reworded_instruction"])) for r in rows) == [
        (3, False), (3, True), (5, False), (5, True)]
    assert (out / "table_reworded.md").is_file()
    from uamcts.agent.evaluation import EpisodeSpec

    name = EpisodeSpec("T2", "wm", 5, "put a slice of bread in the fridge, cold").name
    assert (out / "episodes" / f"{name}.jsonl").is_file()


@pytest.mark.parametrize("extra, needle", [
    (["--seeds", "5-2"], "--seeds"),
    (["--seeds", "x"], "--seeds"),
    (["--seeds", "0-1", "--episodes", "2"], "not both"),
    (["--episodes", "0"], "--episodes must be >= 1"),
    (["--workers", "0"], "--workers must be >= 1"),
    (["--methods", "wm,bogus"], "unknown method 'bogus'"),
    (["--methods", ","], "at least one"),
    (["--tasks", "T2,T9"], "unknown task 'T9'"),
    (["--layout", "mansion"], "unknown layout 'mansion'"),
    (["--world", "moon"], "unknown world 'moon'"),
    (["--robot", "R2D2"], "unknown robot"),
    (["--scorer", "crystal_ball"], "unknown scorer"),
    (["--prior", "horoscope"], "unknown prior"),
    (["--reworded", "/nonexistent/reworded.json"], "--reworded"),
])
def test_eval_bad_arguments_exit_2_before_any_episode(extra, needle, tmp_path, capsys):
    out = tmp_path / "never"
    argv = ["eval", *SMALL, "--tasks", "T2", "--methods", "wm", "--episodes", "1",
            "--workers", "1", "--no-progress", "--out", str(out), *extra]
    assert main(argv) == 2
    _one_error_line(capsys, "uamcts eval: error:", needle)
    assert not out.exists()


def test_eval_reworded_for_an_unknown_task_exits_2(tmp_path, capsys):
    rw = tmp_path / "rw.json"
    rw.write_text(json.dumps({"T9": "nothing"}))
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm", "--episodes", "1",
                 "--reworded", str(rw), "--out", str(tmp_path / "o")]) == 2
    _one_error_line(capsys, "unknown task 'T9'")


def test_eval_missing_world_model_exits_2_before_any_episode(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["eval", *SMALL, "--tasks", "T2", "--methods", "wm", "--episodes", "1",
                 "--world-model", str(tmp_path / "missing.safetensors"), "--out", str(out)]) == 2
    _one_error_line(capsys, "world-model checkpoint", "does not exist")
    assert not out.exists()


def test_eval_requires_out(capsys):
    with pytest.raises(SystemExit) as err:
        main(["eval", "--world", "symbolic"])
    assert err.value.code == 2


# -- demo -----------------------------------------------------------------------------------
DEMO_FILES = ["episode.jsonl", "search_tree.png", "root_uncertainty.png", "imagined_rollout.png",
              "episode.png", "report.md", "summary.json"]


def test_demo_symbolic(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--world", "symbolic", "--simulations", "8", "--max-steps", "2",
                 "--out", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    for f in DEMO_FILES:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    assert not (out / "episode.mp4").exists() and "video" not in s["files"]  # nothing to film
    assert s["task"] == "T1" and s["world"] == "symbolic" and s["out"] == str(out)
    report = (out / "report.md").read_text()
    assert report.startswith("# uamcts demo: T1, method full")
    assert "![search trees](search_tree.png)" in report
    lines = (out / "episode.jsonl").read_text().splitlines()
    assert len(lines) == s["steps"] and report.count("\n| ") >= s["steps"]


def test_demo_bad_camera_exits_2(tmp_path, capsys):
    assert main(["demo", "--world", "symbolic", "--camera", "drone", "--out", str(tmp_path)]) == 2
    _one_error_line(capsys, "unknown camera 'drone'")


@pytest.mark.slow
def test_demo_physics(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--max-steps", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}/" in text
    for f in ["episode.mp4", *DEMO_FILES]:
        assert (out / f).is_file() and (out / f).stat().st_size > 0, f
    for f in ("search_tree.png", "root_uncertainty.png", "imagined_rollout.png", "episode.png"):
        assert _png(out / f)
    import imageio.v3 as iio

    frames = iio.imread(out / "episode.mp4", index=None)
    assert frames.ndim == 4 and frames.shape[0] >= 2 and frames.shape[-1] == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["world"] == "physics" and s["files"]["video"] == "episode.mp4"
    assert 1 <= s["steps"] <= 2 and s["sim_time_s"] > 0
    assert "Video: [episode.mp4](episode.mp4)" in (out / "report.md").read_text()
    trace = [json.loads(line) for line in (out / "episode.jsonl").read_text().splitlines()]
    assert len(trace) == s["steps"] and any(t["physics_steps"] > 0 for t in trace)


# -- results that survive damage, one sweep per directory, what is written --------------------
def _eval_argv(out, *extra, tasks="T2", methods="wm", episodes="1"):
    return ["eval", *SMALL, "--tasks", tasks, "--methods", methods, "--episodes", episodes,
            "--workers", "1", "--no-progress", "--out", str(out), *extra]


def test_eval_resume_after_a_blank_first_line_keeps_all_six_episodes(tmp_path, capsys):
    """A finished 6-episode directory whose first line is blank: the rerun resumes all six
    (before: it cut the file at line 1 and ran them all again), sets the line aside and says
    so in one warning; report reads past such a line too."""
    out = tmp_path / "six"
    argv = _eval_argv(out, "--json", methods="wm,full", episodes="3")
    assert main(argv) == 0
    capsys.readouterr()
    rows = (out / "results.jsonl").read_bytes()
    assert len(rows.splitlines()) == 6
    (out / "results.jsonl").write_bytes(b"\n" + rows)
    assert main(["report", str(out), "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["finished"] == 6
    assert [line for line in cap.err.splitlines() if "warning" in line][0].count("blank line") == 1
    assert (out / "results.jsonl").read_bytes() == b"\n" + rows  # report only reads
    assert main(argv) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["ran"] == 0 and s["skipped"] == 6
    assert (out / "results.jsonl").read_bytes() == rows
    rejected = [json.loads(line) for line in (out / "results.rejected.jsonl").read_text().splitlines()]
    assert [(r["line_no"], r["reason"], r["line"]) for r in rejected] == [(1, "blank line", "")]
    warnings = [line for line in cap.err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "moved to" in warnings[0]


def test_compare_and_trend_read_past_invalid_rows(sweep_dir, tmp_path, capsys):
    d = _copy(sweep_dir, tmp_path / "damaged")
    lines = (d / "results.jsonl").read_text().splitlines(keepends=True)
    bad = json.loads(lines[0])
    bad["simulations"] = -1
    (d / "results.jsonl").write_text(json.dumps(bad) + "\n" + "".join(lines[1:]))
    assert main(["compare", str(sweep_dir), str(d), "--json"]) == 0
    cap = capsys.readouterr()
    s = json.loads(cap.out)
    assert s["matched"] == 3 and s["same"] == 3 and len(s["only_a"]) == 1
    assert "line 1: simulations" in cap.err
    assert main(["trend", str(d), "--by", "num_simulations", "--json"]) == 0
    assert sum(p["episodes"] for p in json.loads(capsys.readouterr().out)["points"][0]["methods"].values()) == 3


def test_eval_on_a_directory_another_sweep_holds_exits_2_naming_its_pid(tmp_path, capsys):
    import subprocess
    import sys

    out = tmp_path / "busy"
    hold = ("import sys, time\nfrom uamcts.agent.dirlock import hold_directory\n"
            "with hold_directory(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(60)\n")
    p = subprocess.Popen([sys.executable, "-c", hold, str(out)], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "held"
        assert main(_eval_argv(out)) == 2
        _one_error_line(capsys, "uamcts eval: error:", f"process {p.pid} is running a sweep there")
        assert not (out / "config.json").exists() and not (out / "results.jsonl").exists()
    finally:
        p.kill()
        p.wait(timeout=30)
    assert main(_eval_argv(out)) == 0  # released with its holder


@pytest.mark.parametrize("make, needle", [
    (lambda d: d.write_text("x"), "is a file, not a directory"),
    (lambda d: None, "/proc is not writable"),
])
def test_eval_bad_output_paths_exit_2_before_any_work(make, needle, tmp_path, capsys):
    out = tmp_path / "file"
    make(out)
    target = out if out.exists() else Path("/proc/nope")
    assert main(_eval_argv(target)) == 2
    _one_error_line(capsys, "uamcts eval: error:", f"--out {target}", needle)


def test_eval_under_a_file_exits_2(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(_eval_argv(tmp_path / "f" / "sub")) == 2
    _one_error_line(capsys, "is a file, not a directory")


def test_eval_refuses_a_directory_that_holds_no_sweep(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(_eval_argv(tmp_path)) == 2
    _one_error_line(capsys, "not empty and holds no results.jsonl or config.json or .lock")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_eval_runs_a_repeated_name_once_with_a_note(tmp_path, capsys):
    out = tmp_path / "dup"
    assert main(_eval_argv(out, "--json", tasks="T2,T2", methods="wm,wm")) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["ran"] == 1
    assert "--tasks names T2 more than once; each runs once" in cap.err
    assert "--methods names wm more than once" in cap.err
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["tasks"] == ["T2"] and cfg["methods"] == ["wm"]


@pytest.mark.parametrize("text", ["", "   "])
def test_eval_refuses_an_empty_reworded_instruction(text, tmp_path, capsys):
    rw = tmp_path / "rw.json"
    rw.write_text(json.dumps({"T2": text}))
    out = tmp_path / "never"
    assert main(_eval_argv(out, "--reworded", str(rw))) == 2
    _one_error_line(capsys, "the instruction for T2 is empty")
    assert not out.exists()


def test_eval_says_workers_are_ignored_with_ray(tmp_path, capsys):
    from optional import need_module

    need_module("ray")
    assert main(_eval_argv(tmp_path / "never", "--ray", "127.0.0.1:1")) == 2
    err = capsys.readouterr().err
    assert "--workers is ignored with --ray" in err and "cannot connect to the Ray cluster" in err


def test_eval_planner_budget_override_exits_2_with_one_line(tmp_path, capsys):
    assert main(_eval_argv(tmp_path / "never", "--planner", '{"num_simulations": 8}')) == 2
    _one_error_line(capsys, "uamcts eval: error:", "'num_simulations' is an AgentConfig field")


def test_eval_strict_backends_is_recorded_and_hashed(tmp_path, capsys):
    from uamcts.agent import AgentConfig

    out = tmp_path / "strict"
    assert main(_eval_argv(out, "--strict-backends")) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["agent"]["wm"]["strict_backends"] is True and "--strict-backends" in cfg["command"]
    plain = AgentConfig(world="symbolic", method="wm", num_simulations=8, max_steps=3)
    assert cfg["config_hash"]["wm"] == plain.replace(strict_backends=True).config_hash()
    assert cfg["config_hash"]["wm"] != plain.config_hash()
    row = json.loads((out / "results.jsonl").read_text())
    assert row["config_hash"] == cfg["config_hash"]["wm"]


def test_eval_writes_no_secret_into_config_invocations_or_table(tmp_path, capsys, monkeypatch):
    """Options the model layer should have refused (here let through, and never used: wm
    builds no prior) are redacted in every file the sweep writes about its configuration."""
    from uamcts.agent.config import AgentConfig

    monkeypatch.setattr(AgentConfig, "_check_backend_options", lambda self: None)
    out = tmp_path / "secret"
    options = json.dumps({"extra_params": {"api_key": "sk-live-SECRET"},
                          "headers": {"Authorization": "Bearer SECRET2"}, "mix": 0.5})
    assert main(_eval_argv(out, "--prior-options", options)) == 0
    for name in ("config.json", "invocations.jsonl", "table.md"):
        text = (out / name).read_text()
        assert "SECRET" not in text, name
        assert "***redacted***" in text, name
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["agent"]["wm"]["prior_options"]["mix"] == 0.5
    # the hash is of the real options: the rows' hash is config.json's
    row = json.loads((out / "results.jsonl").read_text())
    assert row["config_hash"] == cfg["config_hash"]["wm"]


def test_trend_by_an_unknown_key_exits_2_listing_the_valid_keys(sweep_dir, tmp_path, capsys):
    twin = _copy(sweep_dir, tmp_path / "twin")
    assert main(["trend", str(sweep_dir), str(twin), "--by", "nope.nope"]) == 2
    line, _ = _one_error_line(capsys, "unknown setting 'nope.nope'", "prior_options.<option>",
                              "num_simulations")
    assert "same value" not in line


def test_report_reads_a_kept_folder_and_writes_nothing_into_it_unless_told_where(sweep_dir, tmp_path,
                                                                                capsys):
    import gzip

    d = _copy(sweep_dir, tmp_path / "kept")
    (d / "results.jsonl.gz").write_bytes(gzip.compress((d / "results.jsonl").read_bytes()))
    (d / "results.jsonl").unlink()
    for name in ("table.md", "table.csv", "success.png"):
        (d / name).unlink(missing_ok=True)
    before = sorted(p.name for p in d.iterdir())
    assert main(["report", str(d), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["finished"] == 4 and s["missing"] == []
    assert sorted(p.name for p in d.iterdir()) == before
    out = tmp_path / "report_of_kept"
    assert main(["report", str(d), "--out", str(out)]) == 0
    assert "| full |" in (out / "table.md").read_text() and _png(out / "success.png")
    assert sorted(p.name for p in d.iterdir()) == before
