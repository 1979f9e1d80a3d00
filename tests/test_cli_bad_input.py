"""Bad input to every `uamcts` command: exit code 2, one message naming the bad value, no
traceback, and nothing started and nothing written.

The corpus runs the CLI in-process. The functions that do a command's work (an episode, the
expert, a collection, a training, an evaluation, a benchmark, building the kitchen) are replaced
by one that fails the test, so an invocation that is not refused before its work shows up at
once instead of running for minutes. A few cases run as subprocesses for the contract as a user
sees it (exit status, stderr).

Placeholders in the argument lists, filled in per test (``tmp_path``):
``{tmp}`` a fresh directory; ``{file}`` an existing regular file; ``{empty}`` an existing empty
directory; ``{junk}`` a non-empty directory no command wrote; ``{missing}`` a path that does not
exist; ``{sweep}`` a copy of the shipped Table I sweep (benchmarks/results/table1, rows
uncompressed); ``{png_dir}``, ``{mp4_dir}``, ``{json_dir}``, ``{st_dir}``: directories named like
the files a flag wants (``shot.png``, ``v.mp4``, ``b.json``, ``m.safetensors``).
"""

from __future__ import annotations

import gzip
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from uamcts.cli import main

REPO = Path(__file__).resolve().parents[1]
SWEEP = REPO / "benchmarks" / "results" / "table1"

# -- the work a refused invocation must never reach -------------------------------------------
WORK = [
    "uamcts.agent.episode.Agent", "uamcts.agent.Agent",
    "uamcts.skills.expert.run_expert",
    "uamcts.sim.kitchen.Kitchen",
    "uamcts.models.world_model.collect.collect",
    "uamcts.models.world_model.train.train",
    "uamcts.models.world_model.heldout.eval_sets",
    "uamcts.models.learned.data.build_dataset",
    "uamcts.models.quality.evaluate_models",
    "uamcts.benchmarks.run_benchmarks",
    "uamcts.agent.evaluation.sweep",
    "uamcts.models.perception.evaluation.evaluate_perception",
]


class ReachedTheWork(AssertionError):
    """The invocation was not refused before its work started."""


def _reached(name):
    def fail(*_a, **_k):
        raise ReachedTheWork(f"{name} was called: the bad input was not refused before the work")
    return fail


@pytest.fixture
def no_work(monkeypatch):
    for target in WORK:
        monkeypatch.setattr(target, _reached(target))


@pytest.fixture(scope="module")
def sweep_copy(tmp_path_factory):
    d = tmp_path_factory.mktemp("shipped") / "table1"
    d.mkdir()
    for name in ("config.json", "invocations.jsonl"):
        shutil.copy(SWEEP / name, d / name)
    with gzip.open(SWEEP / "results.jsonl.gz", "rb") as src, open(d / "results.jsonl", "wb") as dst:
        shutil.copyfileobj(src, dst)
    return d


@pytest.fixture
def places(tmp_path, sweep_copy, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an output that lands in the working directory lands here
    (tmp_path / "a_file.txt").write_text("not what any flag wants\n")
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("someone else's\n")
    for name in ("shot.png", "v.mp4", "b.json", "m.safetensors"):
        (tmp_path / name).mkdir()
    return {"tmp": str(tmp_path), "file": str(tmp_path / "a_file.txt"),
            "empty": str(tmp_path / "empty"), "junk": str(tmp_path / "junk"),
            "missing": str(tmp_path / "missing"), "sweep": str(sweep_copy),
            "png_dir": str(tmp_path / "shot.png"), "mp4_dir": str(tmp_path / "v.mp4"),
            "json_dir": str(tmp_path / "b.json"), "st_dir": str(tmp_path / "m.safetensors")}


def fill_one(word: str, places) -> str:
    for key, value in places.items():
        word = word.replace("{" + key + "}", value)
    return word


def fill(words, places):
    return [fill_one(w, places) for w in words]


def run_cli(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's errors
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# tiny budgets in the symbolic world: even an invocation that got through would be quick
SYM = ["--world", "symbolic", "--simulations", "8", "--max-steps", "3"]
EVAL = ["eval", "--world", "symbolic", "--simulations", "8", "--max-steps", "3", "--tasks", "T2",
        "--methods", "wm", "--workers", "1", "--no-progress"]
LONG = "x" * 300
NAN_JSON = '{"mix": NaN}'

# (argv, needle): the needle must appear in stderr; by default it is the offending token
CASES: list[tuple[list[str], str]] = [
    # -- the command line itself
    (["frobnicate"], "frobnicate"),
    (["--frobnicate"], "--frobnicate"),
    # -- tasks
    (["tasks", "--layout", "moon_base"], "moon_base"),
    (["tasks", "--layout", ""], "unknown layout ''"),
    (["tasks", "--task", "T9"], "T9"),
    (["tasks", "--task", ""], "unknown task ''"),
    (["tasks", "--task", "T1", "--task", "T6"], "T6"),
    (["tasks", "--bogus"], "--bogus"),
    (["tasks", "extra"], "extra"),
    # -- render
    (["render", "--seed", "-1", "--out", "{tmp}/x.png"], "'-1'"),
    (["render", "--seed=-1", "--out", "{tmp}/x.png"], "'-1'"),
    (["render", "--seed", "2147483648", "--out", "{tmp}/x.png"], "2147483648"),
    (["render", "--seed", "abc", "--out", "{tmp}/x.png"], "abc"),
    (["render", "--seed", "1.5", "--out", "{tmp}/x.png"], "1.5"),
    (["render", "--seed", "", "--out", "{tmp}/x.png"], "--seed"),
    (["render", "--size", "0", "--out", "{tmp}/x.png"], "'0'"),
    (["render", "--size", "-5", "--out", "{tmp}/x.png"], "-5"),
    (["render", "--size", "100000", "--out", "{tmp}/x.png"], "100000"),
    (["render", "--size", "nan", "--out", "{tmp}/x.png"], "nan"),
    (["render", "--size", "1e3", "--out", "{tmp}/x.png"], "1e3"),
    (["render", "--task", "T9", "--out", "{tmp}/x.png"], "T9"),
    (["render", "--layout", "mansion", "--out", "{tmp}/x.png"], "mansion"),
    (["render", "--robot", "R2D2", "--out", "{tmp}/x.png"], "R2D2"),
    (["render", "--camera", "drone", "--out", "{tmp}/x.png"], "drone"),
    (["render", "--camera", "", "--out", "{tmp}/x.png"], "unknown camera ''"),
    (["render", "--out", "{tmp}/x.jpg"], "x.jpg"),
    (["render", "--out", ""], "--out"),
    (["render"], "--out"),
    (["render", "--out", "/proc/nope/x.png"], "/proc/nope/x.png"),
    (["render", "--out", "/proc/x.png"], "/proc/x.png"),
    (["render", "--out", "{file}/x.png"], "a_file.txt"),
    (["render", "--out", "{png_dir}"], "shot.png"),
    (["render", "--out", "{tmp}/" + LONG + ".png"], LONG),
    # -- expert
    (["expert", "--seed", "-1"], "'-1'"),
    (["expert", "--seed", "99999999999"], "99999999999"),
    (["expert", "--task", "T0"], "T0"),
    (["expert", "--layout", "mansion"], "mansion"),
    (["expert", "--robot", "R2D2"], "R2D2"),
    (["expert", "--grasp", "magnetic"], "magnetic"),
    (["expert", "--camera", "drone"], "drone"),
    (["expert", "--video", "/proc/nope/v.mp4"], "/proc/nope/v.mp4"),
    (["expert", "--video", "{tmp}/v.avi"], "v.avi"),
    (["expert", "--video", "{file}/v.mp4"], "a_file.txt"),
    (["expert", "--video", "{mp4_dir}"], "v.mp4"),
    (["expert", "--video", ""], "--video"),
    (["expert", "--timestep", "0"], "'0'"),
    (["expert", "--timestep", "-0.004"], "-0.004"),
    (["expert", "--timestep", "nan"], "nan"),
    (["expert", "--timestep", "inf"], "inf"),
    (["expert", "--timestep", "0.5"], "0.5"),
    (["expert", "--timestep", "fast"], "fast"),
    (["expert", "extra"], "extra"),
    # -- plan
    (["plan", "--seed", "-1"], "'-1'"),
    (["plan", *SYM, "--seed", "10e"], "10e"),
    (["plan", *SYM, "--task", "T9"], "T9"),
    (["plan", *SYM, "--task", ""], "unknown task ''"),
    (["plan", *SYM, "--method", "wm+magic"], "wm+magic"),
    (["plan", *SYM, "--method", ""], "unknown method ''"),
    (["plan", "--world", "moon"], "moon"),
    (["plan", *SYM, "--layout", "mansion"], "mansion"),
    (["plan", *SYM, "--robot", "R2D2"], "R2D2"),
    (["plan", *SYM, "--scorer", "crystal_ball"], "crystal_ball"),
    (["plan", *SYM, "--prior", "horoscope"], "horoscope"),
    (["plan", "--world", "symbolic", "--simulations", "0"], "got 0"),
    (["plan", "--world", "symbolic", "--simulations", "-5"], "-5"),
    (["plan", "--world", "symbolic", "--simulations", "1000000"], "1000000"),
    (["plan", "--simulations", "1000000"], "1000000"),
    (["plan", "--world", "symbolic", "--simulations", "nan"], "nan"),
    (["plan", "--world", "symbolic", "--simulations", "1.5"], "1.5"),
    (["plan", "--world", "symbolic", "--max-steps", "0"], "got 0"),
    (["plan", "--world", "symbolic", "--max-steps", "-1"], "-1"),
    (["plan", "--world", "symbolic", "--max-steps", "100000"], "100000"),
    (["plan", *SYM, "--retry-limit", "-1"], "-1"),
    (["plan", *SYM, "--retry-limit", "1000"], "1000"),
    (["plan", *SYM, "--revisit-limit", "-1"], "-1"),
    (["plan", *SYM, "--revisit-limit", "101"], "101"),
    (["plan", "--timestep", "nan"], "nan"),
    (["plan", "--timestep", "0.5"], "0.5"),
    (["plan", "--timestep", "-1"], "-1"),
    (["plan", *SYM, "--timestep", "0.004"], "symbolic"),
    (["plan", *SYM, "--no-op-mask", "maybe"], "maybe"),
    (["plan", *SYM, "--planner", "{oops"], "{oops"),
    (["plan", *SYM, "--planner", "[1, 2]"], "[1, 2]"),
    (["plan", *SYM, "--planner", '"horizon"'], '"horizon"'),
    (["plan", *SYM, "--planner", '{"bogus": 1}'], "bogus"),
    (["plan", *SYM, "--planner", '{"horizon": NaN}'], "NaN"),
    (["plan", *SYM, "--planner", ""], "--planner"),
    (["plan", *SYM, "--prior-options", "[1]"], "[1]"),
    (["plan", *SYM, "--prior-options", NAN_JSON], "NaN"),
    (["plan", *SYM, "--prior-options", '{"mix": Infinity}'], "Infinity"),
    (["plan", *SYM, "--prior-options", '{"mix": -Infinity}'], "Infinity"),
    (["plan", *SYM, "--prior-options", '{"mix": 1e999}'], "1e999"),
    (["plan", *SYM, "--prior-options", '{"mix": "lots"}'], "lots"),
    (["plan", *SYM, "--prior-options", '{"cache_size": -1}'], "cache_size"),
    (["plan", *SYM, "--prior-options", '{"tempreature": 2}'], "tempreature"),
    (["plan", *SYM, "--prior-options", "null"], "null"),
    (["plan", *SYM, "--prior-options", '{"mix": 0.5'], '{"mix": 0.5'),
    (["plan", *SYM, "--prior-options", "[" * 100_000], "--prior-options"),
    (["plan", *SYM, "--scorer-options", '{"nosie": 1}'], "nosie"),
    (["plan", *SYM, "--scorer-options", "42"], "42"),
    (["plan", *SYM, "--scorer-options", '{"noise": NaN}'], "NaN"),
    (["plan", *SYM, "--world-model", "{missing}/wm.safetensors"], "missing"),
    (["plan", *SYM, "--world-model", "{file}"], "a_file.txt"),
    (["plan", *SYM, "--world-model", "{empty}"], "empty"),
    (["plan", *SYM, "--instruction", ""], "--instruction"),
    (["plan", *SYM, "--instruction", "   "], "--instruction"),
    (["plan", "--json", "--out", "/proc/nope/x.jsonl"], "/proc/nope/x.jsonl"),
    (["plan", *SYM, "--out", "{empty}"], "empty"),
    (["plan", *SYM, "--out", "{file}/x.jsonl"], "a_file.txt"),
    (["plan", *SYM, "--out", ""], "--out"),
    (["plan", *SYM, "--bogus-flag"], "--bogus-flag"),
    (["plan", *SYM, "--grounder", "bogus"], "bogus"),
    (["plan", *SYM, "--grounder-options", '{"threshold": NaN}'], "NaN"),
    (["plan", *SYM, "--grounder-options", "[0.5]"], "[0.5]"),
    (["plan", *SYM, "--grounder-options", '{"thresold": 0.5}'], "thresold"),
    # -- ground
    (["ground"], "TEXT"),
    (["ground", ""], "''"),
    (["ground", "   "], "'   '"),
    (["ground", "put the apple in the fridge", "--seed", "-1"], "'-1'"),
    (["ground", "put the apple in the fridge", "--task", "T9"], "T9"),
    (["ground", "put the apple in the fridge", "--layout", "mansion"], "mansion"),
    (["ground", "put the apple in the fridge", "--grounder", "bogus"], "bogus"),
    (["ground", "put the apple in the fridge", "--grounder-options", '{"threshold": NaN}'], "NaN"),
    (["ground", "put the apple in the fridge", "--grounder-options", "{oops"], "{oops"),
    (["ground", "put the apple in the fridge", "--goal", "in(apple,fridge)"], "--goal"),
    # -- eval-grounders
    (["eval-grounders", "--grounders", "bogus"], "bogus"),
    (["eval-grounders", "--grounders", ","], "','"),
    (["eval-grounders", "--suites", "nope"], "nope"),
    (["eval-grounders", "--suites", "{missing}.json"], "missing"),
    (["eval-grounders", "--grounder-options", '{"threshold": 3}'], "threshold"),
    (["eval-grounders", "--grounder-options", '{"threshold": Infinity}'], "Infinity"),
    (["plan", "--world", "symbolic", "--grasp", "physical"], "grasp"),
    (["eval", "--grasp", "welded"], "welded"),
    (["eval-grounders", "--sample", "0"], "'0'"),
    (["eval-grounders", "--sets", "test99"], "test99"),
    (["eval-grounders", "--sets", ","], "','"),
    (["eval-grounders", "--sample", "many"], "'many'"),
    (["eval-grounders", "--out", "{file}"], "a_file.txt"),
    (["eval-grounders", "--out", "/proc/nope/g"], "/proc/nope/g"),
    # -- eval with a suite and the language flags
    ([*EVAL, "--episodes", "1", "--suite", "nope", "--out", "{tmp}/s"], "nope"),
    ([*EVAL, "--episodes", "1", "--suite", "{missing}.json", "--out", "{tmp}/s"], "missing"),
    ([*EVAL, "--episodes", "1", "--suite", "unseen", "--tasks", "U99", "--out", "{tmp}/s"], "U99"),
    ([*EVAL, "--episodes", "1", "--grounder", "bogus", "--out", "{tmp}/s"], "bogus"),
    ([*EVAL, "--episodes", "1", "--rewordings", "--reworded", "{file}", "--out", "{tmp}/s"],
     "--rewordings"),
    # -- eval
    ([*EVAL, "--episodes", "1", "--out", "{file}"], "a_file.txt"),
    ([*EVAL, "--episodes", "1", "--out", "/proc/nope/sweep"], "/proc/nope/sweep"),
    ([*EVAL, "--episodes", "1", "--out", "{file}/sweep"], "a_file.txt"),
    ([*EVAL, "--episodes", "1", "--out", ""], "--out"),
    ([*EVAL, "--episodes", "1", "--out", "{junk}"], "junk"),
    ([*EVAL, "--seeds", "5-2", "--out", "{tmp}/s"], "5-2"),
    ([*EVAL, "--seeds", "a-b", "--out", "{tmp}/s"], "a-b"),
    ([*EVAL, "--seeds", "1-", "--out", "{tmp}/s"], "1-"),
    ([*EVAL, "--seeds", "-", "--out", "{tmp}/s"], "'-'"),
    ([*EVAL, "--seeds", "", "--out", "{tmp}/s"], "--seeds"),
    ([*EVAL, "--seeds", "0,1,x", "--out", "{tmp}/s"], "0,1,x"),
    ([*EVAL, "--seeds", "4294967296", "--out", "{tmp}/s"], "4294967296"),
    ([*EVAL, "--episodes", "0", "--out", "{tmp}/s"], "0"),
    ([*EVAL, "--episodes", "-3", "--out", "{tmp}/s"], "-3"),
    ([*EVAL, "--episodes", "100000", "--out", "{tmp}/s"], "100000"),
    ([*EVAL, "--episodes", "3", "--seeds", "0-2", "--out", "{tmp}/s"], "--seeds"),
    ([*EVAL, "--episodes", "1", "--workers", "0", "--out", "{tmp}/s"], "0"),
    ([*EVAL, "--episodes", "1", "--workers", "1000", "--out", "{tmp}/s"], "1000"),
    ([*EVAL, "--episodes", "1", "--methods", "wm,bogus", "--out", "{tmp}/s"], "bogus"),
    ([*EVAL, "--episodes", "1", "--methods", ",", "--out", "{tmp}/s"], "--methods"),
    ([*EVAL, "--episodes", "1", "--tasks", "T2,T9", "--out", "{tmp}/s"], "T9"),
    ([*EVAL, "--episodes", "1", "--tasks", "", "--out", "{tmp}/s"], "--tasks"),
    ([*EVAL, "--episodes", "1", "--reworded", "{missing}/rw.json", "--out", "{tmp}/s"], "rw.json"),
    ([*EVAL, "--episodes", "1", "--reworded", "{file}", "--out", "{tmp}/s"], "a_file.txt"),
    ([*EVAL, "--episodes", "1", "--simulations", "1000000", "--out", "{tmp}/s"], "1000000"),
    ([*EVAL, "--episodes", "1", "--prior-options", NAN_JSON, "--out", "{tmp}/s"], "NaN"),
    ([*EVAL, "--episodes", "1", "--prior-options", '{"mix": "lots"}', "--out", "{tmp}/s"], "lots"),
    ([*EVAL, "--episodes", "1"], "--out"),
    # -- report
    (["report", "{missing}"], "missing"),
    (["report", "{sweep}", "--out", "{file}"], "a_file.txt"),
    (["report", "{sweep}", "--out", ""], "''"),
    (["report", "{file}"], "a_file.txt"),
    (["report", "{empty}"], "empty"),
    (["report", "{junk}"], "junk"),
    (["report", ""], "''"),
    (["report"], "DIR"),
    (["report", "{sweep}", "{sweep}"], "unrecognized arguments"),
    # -- compare
    (["compare", "{sweep}", "{missing}"], "missing"),
    (["compare", "{missing}", "{sweep}"], "missing"),
    (["compare", "{sweep}", "{file}"], "a_file.txt"),
    (["compare", "{sweep}", "{empty}"], "empty"),
    (["compare", "{sweep}", "{sweep}", "--sim-time-tolerance", "-1"], "-1"),
    (["compare", "{sweep}", "{sweep}", "--sim-time-tolerance", "nan"], "nan"),
    (["compare", "{sweep}", "{sweep}", "--sim-time-tolerance", "inf"], "inf"),
    (["compare", "{sweep}", "{sweep}", "--max-listed", "-1"], "-1"),
    (["compare", "{sweep}", "{sweep}", "--out", "/proc/nope/cmp.md"], "/proc/nope/cmp.md"),
    (["compare", "{sweep}", "{sweep}", "--out", "{empty}"], "empty"),
    (["compare", "{sweep}", "{sweep}", "--out", "{file}/cmp.md"], "a_file.txt"),
    (["compare", "{sweep}"], "DIR_B"),
    # -- trend
    (["trend", "{missing}", "--by", "prior_options.mix"], "missing"),
    (["trend", "{file}", "--by", "prior_options.mix"], "a_file.txt"),
    (["trend", "{sweep}"], "--by"),
    (["trend", "{sweep}", "--by", "no_such.key"], "no_such.key"),
    (["trend", "{sweep}", "--by", "prior_options.mix", "--methods", "wm,best"], "best"),
    (["trend", "{sweep}", "--by", "prior_options.mix", "--out", "{file}"], "a_file.txt"),
    (["trend", "{sweep}", "--by", "prior_options.mix", "--out", "/proc/nope/trend"], "/proc/nope/trend"),
    (["trend", "--by", "prior_options.mix"], "DIR"),
    # -- demo
    (["demo", "--seed", "-1"], "'-1'"),
    (["demo", "--task", "T9"], "T9"),
    (["demo", "--camera", "drone"], "drone"),
    (["demo", "--video-every", "0"], "'0'"),
    (["demo", "--video-every", "-1"], "-1"),
    (["demo", "--video-every", "10000000"], "10000000"),
    (["demo", "--out", "{file}"], "a_file.txt"),
    (["demo", "--out", "/proc/nope/demo"], "/proc/nope/demo"),
    (["demo", "--out", "{file}/demo"], "a_file.txt"),
    (["demo", "--out", "{junk}"], "junk"),
    (["demo", "--out", ""], "--out"),
    (["demo", "--simulations", "1000000", "--out", "{tmp}/d"], "1000000"),
    (["demo", "--world", "moon", "--out", "{tmp}/d"], "moon"),
    (["demo", "--prior-options", '{"mix": "lots"}', "--out", "{tmp}/d"], "lots"),
    (["demo", "--prior-options", '{"cache_size": -1}', "--out", "{tmp}/d"], "cache_size"),
    (["demo", "--scorer-options", "[]", "--out", "{tmp}/d"], "[]"),
    # -- collect
    (["collect", "--transitions", "0", "--out", "{tmp}/data"], "'0'"),
    (["collect", "--transitions", "-1", "--out", "{tmp}/data"], "-1"),
    (["collect", "--transitions", "100000000000", "--out", "{tmp}/data"], "100000000000"),
    (["collect", "--transitions", "abc", "--out", "{tmp}/data"], "abc"),
    (["collect", "--out", "{tmp}/data"], "--transitions"),
    (["collect", "--transitions", "10"], "--out"),
    (["collect", "--transitions", "10", "--out", "{file}"], "a_file.txt"),
    (["collect", "--transitions", "10", "--out", "/proc/nope/data"], "/proc/nope/data"),
    (["collect", "--transitions", "10", "--out", "{junk}"], "junk"),
    (["collect", "--transitions", "10", "--out", ""], "--out"),
    (["collect", "--transitions", "10", "--workers", "0", "--out", "{tmp}/data"], "'0'"),
    (["collect", "--transitions", "10", "--workers", "1000", "--out", "{tmp}/data"], "1000"),
    (["collect", "--transitions", "10", "--source", "moon", "--out", "{tmp}/data"], "moon"),
    (["collect", "--transitions", "10", "--split", "test", "--out", "{tmp}/data"], "test"),
    (["collect", "--transitions", "10", "--seed", "-1", "--out", "{tmp}/data"], "'-1'"),
    (["collect", "--transitions", "10", "--shard-size", "0", "--out", "{tmp}/data"], "'0'"),
    (["collect", "--transitions", "10", "--p-expert", "1.5", "--out", "{tmp}/data"], "1.5"),
    (["collect", "--transitions", "10", "--p-expert", "nan", "--out", "{tmp}/data"], "nan"),
    (["collect", "--transitions", "10", "--p-applicable", "-0.1", "--out", "{tmp}/data"], "-0.1"),
    (["collect", "--transitions", "10", "--probes", "-1", "--out", "{tmp}/data"], "-1"),
    (["collect", "--transitions", "10", "--source", "symbolic", "--probes", "1000",
      "--out", "{tmp}/data"], "1000"),
    (["collect", "--transitions", "10", "--probes", "3", "--out", "{tmp}/data"], "--probes"),
    # -- train-wm
    (["train-wm", "--data", "{missing}", "--out", "{tmp}/ck"], "missing"),
    (["train-wm", "--data", "{file}", "--out", "{tmp}/ck"], "a_file.txt"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck"], "empty"),
    (["train-wm", "--out", "{tmp}/ck"], "--data"),
    (["train-wm", "--data", "{empty}"], "--out"),
    (["train-wm", "--data", "{empty}", "--out", "{file}"], "a_file.txt"),
    (["train-wm", "--data", "{empty}", "--out", "/proc/nope/ck"], "/proc/nope/ck"),
    (["train-wm", "--data", "{empty}", "--out", "{junk}"], "junk"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--members", "0"], "'0'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--members", "1000"], "1000"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--hidden", "128,abc"], "128,abc"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--hidden", "0"], "'0'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--hidden", ""], "--hidden"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--hidden", "1000000"], "1000000"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--feature-hidden", "-1"], "-1"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--heads", "tree"], "tree"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--epochs", "0"], "'0'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--epochs", "nan"], "nan"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--batch-size", "0"], "'0'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--lr", "-1"], "-1"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--lr", "inf"], "inf"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--time-budget", "0"], "'0'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--time-budget", "nan"], "nan"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--budget-clock", "sundial"], "sundial"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--threads", "-1"], "-1"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--probe-fraction", "1.0"], "1.0"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--physics-fraction", "nan"], "nan"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--probe-fraction", "0.6",
      "--physics-fraction", "0.6"], "0.6"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--seed", "-1"], "'-1'"),
    (["train-wm", "--data", "{empty}", "--out", "{tmp}/ck", "--max-transitions", "-1"], "-1"),
    # -- eval-wm
    (["eval-wm", "--checkpoint", "{missing}"], "missing"),
    (["eval-wm", "--checkpoint", "{file}"], "a_file.txt"),
    (["eval-wm", "--data", "{missing}", "--out", "{tmp}/e"], "missing"),
    (["eval-wm", "--source", "moon"], "moon"),
    (["eval-wm", "--transitions", "0"], "'0'"),
    (["eval-wm", "--transitions", "100000000"], "100000000"),
    (["eval-wm", "--seed", "-1"], "'-1'"),
    (["eval-wm", "--all-action-seeds", "-1"], "-1"),
    (["eval-wm", "--backend", "jax"], "jax"),
    (["eval-wm", "--out", "{file}"], "a_file.txt"),
    (["eval-wm", "--out", "/proc/nope/evalwm"], "/proc/nope/evalwm"),
    (["eval-wm", "--out", "{junk}"], "junk"),
    (["eval-wm", "--out", ""], "--out"),
    # -- eval-perception
    (["eval-perception", "--checkpoint", "{missing}"], "missing"),
    (["eval-perception", "--checkpoint", "{file}"], "a_file.txt"),
    (["eval-perception", "--seeds", "x"], "x"),
    (["eval-perception", "--layout", "moon"], "moon"),
    (["eval-perception", "--tasks", "T9"], "T9"),
    (["eval-perception", "--robot", "R2D2"], "R2D2"),
    (["eval-perception", "--workers", "0"], "0"),
    (["eval-perception", "--out", "{tmp}/figures.txt"], "figures.txt"),
    (["eval-perception", "--out", "/proc/nope/p.json"], "/proc/nope/p.json"),
    (["plan", "--world", "symbolic", "--perception", "learned"], "perception"),
    (["eval", "--perception", "sonar"], "sonar"),
    # -- train-scorer
    (["train-scorer", "--out", "{tmp}/ck", "--tasks", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--tasks", "1000000"], "1000000"),
    (["train-scorer", "--out", "{tmp}/ck", "--members", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--hidden", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--epochs", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--lr", "nan"], "nan"),
    (["train-scorer", "--out", "{tmp}/ck", "--dagger-temperature", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--dagger-explore", "2"], "'2'"),
    (["train-scorer", "--out", "{tmp}/ck", "--dagger-rounds", "-1"], "-1"),
    (["train-scorer", "--out", "{tmp}/ck", "--progress-label", "fuzzy"], "fuzzy"),
    (["train-scorer", "--out", "{tmp}/ck", "--dagger-prior", "{missing}"], "missing"),
    (["train-scorer", "--out", "{file}"], "a_file.txt"),
    (["train-scorer", "--out", "/proc/nope/ck"], "/proc/nope/ck"),
    (["train-scorer", "--out", "{junk}"], "junk"),
    (["train-scorer", "--out", "{tmp}/ck", "--threads", "0"], "'0'"),
    (["train-scorer", "--out", "{tmp}/ck", "--seed", "-1"], "'-1'"),
    # -- train-prior
    (["train-prior", "--out", "{tmp}/ck", "--replan-fraction", "1.5"], "1.5"),
    (["train-prior", "--out", "{tmp}/ck", "--walks", "-1"], "-1"),
    (["train-prior", "--out", "{tmp}/ck", "--walk-len", "1000"], "1000"),
    (["train-prior", "--out", "{tmp}/ck", "--seeds-per-task", "0"], "'0'"),
    (["train-prior", "--out", "{tmp}/ck", "--task-seed", "-1"], "'-1'"),
    (["train-prior", "--out", "{st_dir}"], "m.safetensors"),
    (["train-prior", "--out", "/proc/nope/p.safetensors"], "/proc/nope/p.safetensors"),
    (["train-prior", "--out", "{tmp}/ck", "--progress-label", "blend"], "--progress-label"),
    # -- eval-models
    (["eval-models", "--priors", "bogus"], "bogus"),
    (["eval-models", "--scorers", "bogus"], "bogus"),
    (["eval-models", "--priors", ""], "--priors"),
    (["eval-models", "--scorers", ","], "--scorers"),
    (["eval-models", "--seeds", "5-2"], "5-2"),
    (["eval-models", "--seeds", "a-b"], "a-b"),
    (["eval-models", "--seeds", "1-"], "1-"),
    (["eval-models", "--seeds", "-"], "'-'"),
    (["eval-models", "--seeds", ""], "--seeds"),
    (["eval-models", "--seeds", "0-99999999"], "0-99999999"),
    (["eval-models", "--seeds", "4294967296"], "4294967296"),
    (["eval-models", "--layout", "mansion"], "mansion"),
    (["eval-models", "--prior-options", "[1]"], "[1]"),
    (["eval-models", "--prior-options", '{"learned": 3}'], "learned"),
    (["eval-models", "--prior-options", '{"learned": {"tempreature": 1}}'], "tempreature"),
    (["eval-models", "--prior-options", '{"nope": {}}'], "nope"),
    (["eval-models", "--scorer-options", '{"oracle": {"noise": NaN}}'], "NaN"),
    (["eval-models", "--scorer-options", "{bad"], "{bad"),
    # -- bench
    (["bench", "--only", "nope"], "nope"),
    (["bench", "--only", ""], "--only"),
    (["bench", "--only", "planner,nope"], "nope"),
    (["bench", "--out", "{tmp}/b.txt"], "b.txt"),
    (["bench", "--out", "/proc/nope/b.json"], "/proc/nope/b.json"),
    (["bench", "--out", "{json_dir}"], "b.json"),
    (["bench", "--out", "{file}/b.json"], "a_file.txt"),
    (["bench", "--out", ""], "--out"),
]


def _id(case) -> str:
    argv, _ = case
    text = " ".join(a if a else "''" for a in argv)
    # the shared prefixes say nothing about the case
    text = text.replace(" ".join(EVAL), "eval ...").replace(" ".join(SYM), "...")
    return text if len(text) <= 100 else text[:97] + "..."


def _check_refused(code, out, err, needle, argv):
    assert code == 2, f"exit {code} for {argv}\nstdout: {out[-500:]}\nstderr: {err[-1500:]}"
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert lines and "error:" in lines[-1], err
    assert needle in err, f"{needle!r} not named in: {err}"


@pytest.mark.parametrize("case", CASES, ids=[_id(c) for c in CASES])
def test_bad_input_exits_2_naming_the_value(case, places, no_work, capsys):
    argv, needle = case
    argv = fill(argv, places)
    code, out, err = run_cli(argv, capsys)
    _check_refused(code, out, err, fill_one(needle, places), argv)


def test_the_corpus_covers_every_command_and_is_large():
    from uamcts.cli import COMMANDS

    covered = {argv[0] for argv, _ in CASES}
    assert set(COMMANDS) <= covered, set(COMMANDS) - covered
    assert len(CASES) >= 150


# -- a refused invocation creates nothing ------------------------------------------------------
NOTHING_CREATED = [
    ["render", "--seed", "-1", "--out", "{tmp}/new/sub/x.png"],
    ["render", "--camera", "drone", "--out", "{tmp}/new/x.png"],
    ["render", "--out", "{tmp}/new/x.jpg"],
    ["expert", "--grasp", "magnetic", "--video", "{tmp}/new/v.mp4"],
    ["plan", *SYM, "--task", "T9", "--out", "{tmp}/new/t.jsonl"],
    ["plan", *SYM, "--prior-options", NAN_JSON, "--out", "{tmp}/new/t.jsonl"],
    ["demo", "--camera", "drone", "--out", "{tmp}/new/demo"],
    ["demo", "--simulations", "1000000", "--out", "{tmp}/new/demo"],
    ["collect", "--transitions", "0", "--out", "{tmp}/new/data"],
    ["collect", "--transitions", "10", "--probes", "3", "--out", "{tmp}/new/data"],
    ["train-wm", "--data", "{missing}", "--out", "{tmp}/new/ck"],
    ["train-scorer", "--dagger-prior", "{missing}", "--out", "{tmp}/new/ck"],
    ["eval-wm", "--checkpoint", "{missing}", "--out", "{tmp}/new/e"],
    ["eval-wm", "--data", "{missing}", "--out", "{tmp}/new/e"],
    ["eval-models", "--seeds", "0-99999999"],
    ["bench", "--only", "nope", "--out", "{tmp}/new/b.json"],
    [*EVAL, "--methods", "bogus", "--episodes", "1", "--out", "{tmp}/new/sweep"],
    [*EVAL, "--seeds", "5-2", "--out", "{tmp}/new/sweep"],
    ["trend", "{missing}", "--by", "prior_options.mix", "--out", "{tmp}/new/t"],
    ["compare", "{missing}", "{missing}", "--out", "{tmp}/new/c.md"],
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.mark.parametrize("argv", NOTHING_CREATED, ids=[_id((a, "")) for a in NOTHING_CREATED])
def test_a_refused_invocation_creates_nothing(argv, places, no_work, capsys, monkeypatch):
    root = Path(places["tmp"])
    monkeypatch.chdir(root)  # a default output under the working directory would show up too
    before = _tree(root)
    code, out, err = run_cli(fill(argv, places), capsys)
    assert code == 2, err
    assert "Traceback" not in err, err
    assert _tree(root) == before, sorted(_tree(root) - before)


# -- the helpers -----------------------------------------------------------------------------
def test_check_output_file_and_dir_refuse_with_the_path_and_the_reason(tmp_path):
    from uamcts.agent.cli_args import check_output_dir, check_output_file
    from uamcts.errors import ConfigError

    f = tmp_path / "f.txt"
    f.write_text("x")
    d = tmp_path / "d"
    d.mkdir()
    refused = [
        (lambda: check_output_file(d, "--out"), "is a directory"),
        (lambda: check_output_file(f / "x.png", "--out"), "is a file, not a directory"),
        (lambda: check_output_file("/proc/nope/x.png", "--out"), "not writable"),
        (lambda: check_output_file(tmp_path / "no" / "x.png", "--out", parents=False),
         "does not exist"),
        (lambda: check_output_file(tmp_path / "x.jpg", "--out", suffix=".png"), ".png"),
        (lambda: check_output_file("/dev/null", "--out"), "not a regular file"),
        (lambda: check_output_file(str(tmp_path) + "/sub/", "--out"), "names a directory"),
        (lambda: check_output_file("", "--out"), "--out must name a file"),
        (lambda: check_output_dir(f, "--out"), "is a file, not a directory"),
        (lambda: check_output_dir(f / "sub", "--out"), "is a file, not a directory"),
        (lambda: check_output_dir("/proc/nope", "--out"), "not writable"),
        (lambda: check_output_dir(tmp_path, "--out", must_be_empty_or_resumable="results.jsonl"),
         "holds no results.jsonl"),
        (lambda: check_output_dir("", "--out"), "--out must name a directory"),
    ]
    for call, needle in refused:
        with pytest.raises(ConfigError, match=None) as err:
            call()
        assert needle in str(err.value) and "--out" in str(err.value), str(err.value)
        assert "\n" not in str(err.value)
    # accepted: a new path under a missing parent, an existing file (replaced), an empty or a
    # resumable directory; the probe leaves nothing behind
    assert check_output_file(tmp_path / "a" / "b" / "x.png", "--out", suffix=".png").name == "x.png"
    assert check_output_file(f, "--out") == f
    check_output_dir(d, "--out", must_be_empty_or_resumable="results.jsonl")
    (d / "results.jsonl").write_text("")
    check_output_dir(d, "--out", must_be_empty_or_resumable=("results.jsonl",))
    check_output_dir(tmp_path / "new" / "dir", "--out")
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["d", "f.txt", "results.jsonl"]


def test_output_writers_keep_their_temporary_file_beside_the_target_and_remove_it(tmp_path):
    from uamcts.agent.cli_args import output_file, write_output_text
    from uamcts.errors import ConfigError

    target = tmp_path / "out" / "x.jsonl"
    write_output_text(target, "one\n")
    assert target.read_text() == "one\n"
    with pytest.raises(RuntimeError):
        with output_file(target) as tmp:
            assert tmp.parent == target.parent and tmp.suffix == ".jsonl"
            tmp.write_text("half")
            raise RuntimeError("the writer failed")
    assert target.read_text() == "one\n"  # untouched
    assert sorted(p.name for p in target.parent.iterdir()) == ["x.jsonl"]
    # a directory where the file should go (plan --out DIR): one line, no DIR.tmpNNNN beside it
    (tmp_path / "adir").mkdir()
    with pytest.raises(ConfigError, match="adir"):
        write_output_text(tmp_path / "adir", "x")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "out"]


@pytest.mark.parametrize("text, needle", [
    ("NaN", "NaN"), ('{"a": NaN}', "NaN"), ('{"a": [Infinity]}', "Infinity"),
    ('{"a": -Infinity}', "Infinity"), ('{"a": 1e400}', "1e400"), ("[1]", "list"),
    ('"s"', "string"), ("true", "boolean"), ("null", "null"), ("3", "number"), ("{", "'{'"),
    ("", "''"), ("  ", "'  '"), ("[" * 50_000, "cannot be read"), ('{"a": ' + "9" * 5000 + "}", "cannot be read"),
])
def test_json_object_refuses_what_is_not_a_strict_json_object(text, needle):
    from uamcts.agent.cli_args import json_object
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        json_object(text, "--prior-options", "options")
    assert "--prior-options" in str(err.value) and needle in str(err.value), str(err.value)
    assert json_object(None, "--x", "y") == {}
    assert json_object('{"mix": 0.5, "n": [1, 2.5e3]}', "--x", "y") == {"mix": 0.5, "n": [1, 2500.0]}


def test_seed_ranges_are_counted_before_they_are_made():
    from uamcts.agent.cli_args import CAPS, parse_seeds, seed_count
    from uamcts.errors import ConfigError

    assert parse_seeds("0-2,9") == [0, 1, 2, 9]
    assert seed_count(f"0-{CAPS['seeds'] - 1}") == CAPS["seeds"]
    for text in ("0-99999999", f"0-{CAPS['seeds']}", "0-60000,70000-130000"):
        with pytest.raises(ConfigError, match="at most"):
            parse_seeds(text)
    with pytest.raises(ConfigError, match="2147483647"):
        parse_seeds("2147483648")


def test_every_cap_is_shown_in_the_help(capsys):
    from uamcts.agent.cli_args import CAPS

    shown = {"render": [CAPS["size"], CAPS["seed"]], "plan": [CAPS["simulations"], CAPS["max_steps"],
                                                              CAPS["limit"]],
             "demo": [CAPS["video_every"]], "collect": [CAPS["workers"]],
             "eval-models": [CAPS["seeds"]]}
    for command, caps in shown.items():
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for cap in caps:
            assert str(cap) in text, (command, cap)


def test_no_help_text_tells_the_history_of_the_project(capsys):
    from uamcts.cli import COMMANDS

    for command in COMMANDS:
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split()).lower()
        for word in ("session", "round of work", "fifteenth"):
            assert word not in text, (command, word)


# -- a computed result is not lost to a failed write -------------------------------------------
def test_plan_prints_its_result_before_a_failed_trace_write(monkeypatch, capsys):
    import json

    import uamcts.agent.cli_args as cli_args

    # the path passes the check (replaced here) and fails on writing
    monkeypatch.setattr(cli_args, "check_output_file", lambda path, flag, **_k: Path(path))
    code, out, err = run_cli(["plan", "--task", "T2", *SYM, "--json", "--out", "/proc/nope/x.jsonl"],
                             capsys)
    assert code == 2 and "Traceback" not in err
    assert json.loads(out)["task"] == "T2"
    assert err.strip().splitlines()[-1].startswith("uamcts plan: error: --out /proc/nope/x.jsonl")


# -- as a user sees it: subprocesses -----------------------------------------------------------
def _uamcts(args, timeout=120, **kw):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "uamcts.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


@pytest.mark.parametrize("args, needle", [
    (["render", "--seed", "-1", "--out", "x.png"], "'-1'"),
    (["expert", "--video", "/proc/nope/v.mp4"], "/proc/nope/v.mp4"),  # not after 100 s of physics
    (["plan", "--json", "--out", "/proc/nope/x.jsonl"], "/proc/nope/x.jsonl"),
    (["eval-models", "--seeds", "0-99999999"], "0-99999999"),
    (["collect", "--transitions", "10", "--out", "/proc/nope/d"], "/proc/nope/d"),
])
def test_the_exit_status_and_stderr_a_user_sees(args, needle, tmp_path):
    proc = _uamcts(args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and needle in proc.stderr, proc.stderr
    assert proc.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_a_huge_seed_range_for_eval_is_refused_at_once_not_after_filling_memory(tmp_path):
    """``--seeds 0-99999999`` made a set of 10^8 ints (MemoryError). Run under a 4 GB
    address-space limit so that an unbounded parse fails fast instead of taking the machine."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    proc = _uamcts(["eval", "--world", "symbolic", "--tasks", "T2", "--methods", "wm",
                    "--seeds", "0-99999999", "--out", str(tmp_path / "s")], timeout=120,
                   preexec_fn=limit)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr and "0-99999999" in proc.stderr, proc.stderr[-2000:]
    assert not (tmp_path / "s").exists()
