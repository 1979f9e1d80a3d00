"""The resumable sweep: results.jsonl (append, load, torn lines, SIGKILL), resuming, and the same
results serially, in worker processes and as Ray tasks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from agent_helpers import strip_wall
from uamcts.agent import AgentConfig, StepRecord
from uamcts.agent.evaluation import (RESULTS, EpisodeSpec, ResultsStore, episode_key, make_specs,
                                     parse_seeds, run_spec, sweep)
from uamcts.errors import ConfigError

CFG = AgentConfig(world="symbolic", num_simulations=8, max_steps=3)
SPECS = make_specs(["T2", "T3"], ["wm", "full"], [0, 1])
REPO = Path(__file__).resolve().parents[2]


def _key(r):
    return episode_key(r["task"], r["method"], r["seed"], r["config_hash"],
                       r.get("reworded_instruction"))


def _lines(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def _comparable(rows):
    return sorted((strip_wall(r) for r in rows), key=lambda r: (r["task"], r["method"], r["seed"]))


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    rep = sweep(CFG, SPECS, out, workers=1, progress=False)
    return out, rep


# -- parse_seeds ----------------------------------------------------------------------------
@pytest.mark.parametrize("text, seeds", [
    ("0-9", list(range(10))), ("3", [3]), ("0,2,5-7", [0, 2, 5, 6, 7]), (" 1 , 4 ", [1, 4]),
    ("5-5", [5]), ("2,2,1-2", [1, 2]), ("7,0", [0, 7]), ("0", [0])])
def test_parse_seeds(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["5-2", "", "a", "1-", "-1", "-3-5", "1,,2", "1.5", "0-x",
                                  "1 2", ","])
def test_parse_seeds_rejects(text):
    with pytest.raises(ConfigError, match="--seeds"):
        parse_seeds(text)


# -- specs -----------------------------------------------------------------------------------
def test_make_specs_is_seed_major_with_reworded_copies():
    specs = make_specs(["T1", "T2"], ["wm", "full"], [0, 1], {"T2": "reworded"})
    assert [(s.seed, s.task, s.method) for s in specs[:4]] == [
        (0, "T1", "wm"), (0, "T1", "full"), (0, "T2", "wm"), (0, "T2", "full")]
    plain, reworded = specs[:8], specs[8:]
    assert all(s.instruction is None for s in plain)
    assert [(s.task, s.method, s.seed) for s in reworded] == [
        ("T2", "wm", 0), ("T2", "full", 0), ("T2", "wm", 1), ("T2", "full", 1)]
    assert {s.instruction for s in reworded} == {"reworded"}
    assert len({s.name for s in specs}) == len(specs)
    assert EpisodeSpec("T2", "wm+vlm", 3).name == "T2_wm+vlm_3"
    assert EpisodeSpec("T2", "wm", 3, "x").name == "T2_wm_3_reworded"


def test_episode_key():
    assert episode_key("T1", "wm", "3", "abc") == ("T1", "wm", 3, "abc", "")
    assert episode_key("T1", "wm", 3, "abc", None) == episode_key("T1", "wm", 3, "abc", "")
    assert episode_key("T1", "wm", 3, "abc", "x") != episode_key("T1", "wm", 3, "abc")


# -- ResultsStore ----------------------------------------------------------------------------
def _row(seed, task="T1", method="wm", h="h1", **kw):
    return {"task": task, "method": method, "seed": seed, "config_hash": h, "success": False,
            "reworded_instruction": None, **kw}


def test_store_append_and_load_round_trip(tmp_path):
    s = ResultsStore(tmp_path / "d")
    assert s.load() == [] and not s.path.exists()
    rows = [_row(0), _row(1, value=0.5), _row(0, h="h2"), _row(0, method="full")]
    for r in rows:
        s.append(r)
    s.append(_row(1))  # already recorded: never written again
    assert len(s.path.read_text().splitlines()) == 4
    again = ResultsStore(tmp_path / "d")
    assert again.load() == rows and again.rows == rows
    assert all(again.done(_key(r)) for r in rows)
    assert not again.done(episode_key("T1", "wm", 2, "h1"))


def test_store_keeps_the_first_of_duplicate_lines(tmp_path):
    (tmp_path / RESULTS).write_text(json.dumps(_row(0, v=1)) + "\n" + json.dumps(_row(0, v=2)) + "\n")
    rows = ResultsStore(tmp_path).load()
    assert len(rows) == 1 and rows[0]["v"] == 1


@pytest.mark.parametrize("tail", ["half", "no_newline"])
def test_torn_last_line_is_ignored_and_cut(tmp_path, tail):
    s = ResultsStore(tmp_path)
    s.append(_row(0))
    s.append(_row(1))
    whole = s.path.read_bytes()
    line = json.dumps(_row(2), sort_keys=True).encode()
    torn = line[: len(line) // 2] if tail == "half" else line  # a kill inside the write
    with open(s.path, "ab") as f:
        f.write(torn)
    t = ResultsStore(tmp_path)
    assert [r["seed"] for r in t.load()] == [0, 1]
    assert s.path.read_bytes() == whole  # the torn tail is cut away: appends stay line-aligned
    t.append(_row(2))
    assert [r["seed"] for r in _lines(s.path)] == [0, 1, 2]


def test_store_keeps_unicode_and_non_json_values(tmp_path):
    import numpy as np

    s = ResultsStore(tmp_path)
    s.append(_row(0, text="heat the café's croissant", x=np.float32(0.5), p=Path("/a")))
    r = ResultsStore(tmp_path).load()[0]
    assert r["text"] == "heat the café's croissant" and r["x"] == 0.5 and r["p"] == "/a"


# -- sweep -----------------------------------------------------------------------------------
def test_sweep_writes_rows_and_traces(serial):
    out, rep = serial
    assert rep.ran == len(SPECS) and rep.skipped == 0 and len(rep.rows) == len(SPECS)
    lines = _lines(out / RESULTS)
    assert len(lines) == len(SPECS) and len({_key(r) for r in lines}) == len(SPECS)
    assert {(r["task"], r["method"], r["seed"]) for r in lines} == {
        (s.task, s.method, s.seed) for s in SPECS}
    for r in lines:
        assert "trace" not in r and r["world"] == "symbolic" and r["reworded_instruction"] is None
        assert r["config_hash"] == CFG.replace(method=r["method"]).config_hash()
        trace = _lines(out / "episodes" / f"{r['task']}_{r['method']}_{r['seed']}.jsonl")
        assert len(trace) == r["steps"]
        assert [StepRecord(**s).step for s in trace] == list(range(r["steps"]))
    assert sorted(p.name for p in (out / "episodes").iterdir()) == sorted(
        f"{s.name}.jsonl" for s in SPECS)


def test_rerun_skips_finished_episodes(serial):
    out, rep = serial
    before = (out / RESULTS).read_bytes()
    seen = []
    again = sweep(CFG, SPECS, out, workers=1, progress=False, on_result=seen.append)
    assert again.ran == 0 and again.skipped == len(SPECS) and seen == []
    assert (out / RESULTS).read_bytes() == before
    assert _comparable(again.rows) == _comparable(rep.rows)
    part = sweep(CFG, SPECS[:3], out, workers=1, progress=False)  # a subset: only its rows
    assert part.ran == 0 and {_key(r) for r in part.rows} == {_key(r) for r in rep.rows[:3]}


def test_a_changed_config_is_a_new_episode(serial, tmp_path):
    out, _rep = serial
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(out, d)
    cfg = CFG.replace(num_simulations=9)
    rep = sweep(cfg, SPECS[:2], d, workers=1, progress=False)
    assert rep.ran == 2 and {r["config_hash"] for r in rep.rows} == {
        cfg.replace(method=s.method).config_hash() for s in SPECS[:2]}
    assert len(_lines(d / RESULTS)) == len(SPECS) + 2


def test_rerun_after_a_torn_line_runs_only_the_lost_episode(serial, tmp_path):
    out, rep = serial
    d = tmp_path / "torn"
    d.mkdir()
    lines = (out / RESULTS).read_bytes().splitlines(keepends=True)
    (d / RESULTS).write_bytes(b"".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])
    seen = []
    again = sweep(CFG, SPECS, d, workers=1, progress=False, on_result=seen.append)
    assert again.ran == 1 and again.skipped == len(SPECS) - 1
    assert len(seen) == 1 and _key(seen[0]) == _key(json.loads(lines[-1]))
    got = _lines(d / RESULTS)
    assert len(got) == len(SPECS) and len({_key(r) for r in got}) == len(SPECS)
    assert _comparable(got) == _comparable(_lines(out / RESULTS))


def test_run_spec_with_a_reworded_instruction():
    d = run_spec(CFG, EpisodeSpec("T2", "wm", 0, "put the bread somewhere"))
    assert d["reworded_instruction"] == "put the bread somewhere"
    assert d["instruction"] == "put the bread somewhere" and d["task"] == "T2"
    assert len(d["trace"]) == d["steps"] and d["config_hash"] == CFG.replace(method="wm").config_hash()


def test_reworded_and_plain_episodes_are_different_rows(tmp_path):
    specs = make_specs(["T2"], ["wm"], [0], {"T2": "heat it"})
    rep = sweep(CFG, specs, tmp_path, workers=1, progress=False)
    assert rep.ran == 2 and len({_key(r) for r in rep.rows}) == 2
    assert (tmp_path / "episodes" / "T2_wm_0_reworded.jsonl").is_file()
    assert sweep(CFG, specs, tmp_path, workers=1, progress=False).ran == 0


# -- serial, processes, Ray -------------------------------------------------------------------
#: parallel runs: the first seed of every cell (each worker still runs several episodes)
PAR = SPECS[:4]


def _serial_rows(rep, specs):
    want = {(s.task, s.method, s.seed) for s in specs}
    return [r for r in rep.rows if (r["task"], r["method"], r["seed"]) in want]


def test_processes_give_the_serial_results(serial, tmp_path):
    out, rep = serial
    par = sweep(CFG, PAR, tmp_path, workers=2, progress=False)
    assert par.ran == len(PAR)
    assert _comparable(par.rows) == _comparable(_serial_rows(rep, PAR))
    # the traces too
    for s in PAR:
        a = [strip_wall({"trace": _lines(d / "episodes" / f"{s.name}.jsonl")})
             for d in (out, tmp_path)]
        assert a[0] == a[1], s


def test_ray_gives_the_serial_results(serial, tmp_path):
    import ray  # the default install has the distributed extra: a missing Ray is a failure

    _out, rep = serial
    try:
        got = sweep(CFG, PAR, tmp_path, use_ray=True, progress=False)
    finally:
        ray.shutdown()
    assert got.ran == len(PAR)
    assert _comparable(got.rows) == _comparable(_serial_rows(rep, PAR))


def _eval_cmd(out, *extra):
    return [sys.executable, "-m", "uamcts.cli", "eval", "--world", "symbolic", "--out", str(out),
            "--no-progress", *extra]


def _env(**extra):
    env = dict(os.environ, MUJOCO_GL="egl", PYTHONUNBUFFERED="1", **extra)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run_bounded(cmd, timeout, env, cwd):
    """Run ``cmd``; on timeout SIGKILL its whole session and return None (never hang)."""
    p = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        return None
    return p.returncode, out, err


RAY_BAD = ["--ray", "127.0.0.1:1", "--tasks", "T2", "--methods", "wm", "--episodes", "1",
           "--workers", "1"]


def test_unreachable_ray_address_fails_before_any_episode_without_a_token(tmp_path):
    import ray  # noqa: F401 - the default install has it; a missing Ray fails here
    res = _run_bounded(_eval_cmd(tmp_path / "out", *RAY_BAD), 60,
                       _env(RAY_AUTH_TOKEN_PATH=str(tmp_path / "no_token")), tmp_path)
    assert res is not None, "uamcts eval --ray 127.0.0.1:1 hung for 60 s"
    rc, _out, err = res
    assert rc == 2
    assert "uamcts eval: error: cannot connect to the Ray cluster at '127.0.0.1:1'" in err
    assert not (tmp_path / "out").exists()  # before any episode, before the results directory


@pytest.mark.slow  # starts a subprocess with Ray imported
def test_unreachable_ray_address_fails_fast(tmp_path):
    import ray  # noqa: F401 - the default install has it; a missing Ray fails here
    token = tmp_path / "auth_token"
    token.write_text("0" * 64)
    res = _run_bounded(_eval_cmd(tmp_path / "out", *RAY_BAD), 15,
                       _env(RAY_AUTH_TOKEN_PATH=str(token)), tmp_path)
    assert not (tmp_path / "out" / RESULTS).exists()
    assert res is not None, "uamcts eval --ray 127.0.0.1:1 hung for 15 s (killed)"
    rc, _out, err = res
    assert rc == 2 and "cannot connect to the Ray cluster" in err


# -- a real SIGKILL ---------------------------------------------------------------------------
def test_sigkill_then_rerun_has_every_episode_once(tmp_path, capsys):
    from uamcts.cli import main

    out = tmp_path / "sweep"
    args = ["--tasks", "T2,T3", "--methods", "wm", "--episodes", "6", "--simulations", "8",
            "--max-steps", "6", "--workers", "1"]
    p = subprocess.Popen(_eval_cmd(out, *args), env=_env(), cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    results = out / RESULTS
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            if results.exists() and b"\n" in results.read_bytes():
                break
            time.sleep(0.01)
        finished_early = p.poll() is not None
        os.killpg(p.pid, signal.SIGKILL)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate(timeout=30)
    assert not finished_early, f"the sweep ended before it was killed: {err.decode()[-2000:]}"
    assert p.returncode == -signal.SIGKILL
    before = ResultsStore(out).load()
    assert 1 <= len(before) < 12

    assert main(["eval", "--world", "symbolic", "--out", str(out), "--no-progress", "--json",
                 *args]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["skipped"] == len(before) and summary["ran"] == 12 - len(before)
    rows = _lines(results)  # every line whole
    keys = Counter((r["task"], r["method"], r["seed"]) for r in rows)
    assert keys == Counter({(t, "wm", s): 1 for t in ("T2", "T3") for s in range(6)})
    assert len(list((out / "episodes").glob("*.jsonl"))) == 12


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_pool_workers_quit_when_the_sweep_is_killed(tmp_path):
    out = tmp_path / "sweep"
    args = ["--tasks", "T1,T2", "--methods", "wm", "--episodes", "20", "--workers", "2"]
    p = subprocess.Popen(_eval_cmd(out, *args), env=_env(), cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            workers = [c for c in _children(p.pid)
                       if b"spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes()]
            if len(workers) == 2 and (out / "config.json").exists():
                break
            time.sleep(0.05)
        assert len(workers) == 2 and p.poll() is None, p.stderr.read().decode()[-2000:]
        time.sleep(1.0)  # the workers are in their first episodes
        os.kill(p.pid, signal.SIGKILL)  # the sweep alone, not its process group
        p.wait(timeout=30)  # (not communicate: live workers would hold its stderr open)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers), "workers outlived the killed sweep"
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        try:
            os.killpg(p.pid, signal.SIGKILL)  # whatever is left of the session
        except ProcessLookupError:
            pass


def test_a_failing_episode_stops_the_process_sweep_without_running_the_queue(tmp_path, monkeypatch):
    """An error in the sweep (here raised by the caller's hook on the first result; in the field
    a scene that could not be built) cancels the queued episodes: leaving the pool would otherwise
    run every one before the error is seen. What finished before it is kept."""
    from concurrent.futures import Future

    cancelled = []
    real_cancel = Future.cancel

    def counting_cancel(self):
        ok = real_cancel(self)
        cancelled.append(ok)
        return ok

    monkeypatch.setattr(Future, "cancel", counting_cancel)
    specs = make_specs(["T2", "T3", "T4"], ["wm", "full"], [0, 1, 2])

    def stop(row):
        raise RuntimeError("stop here")

    with pytest.raises(RuntimeError, match="stop here"):
        sweep(CFG, specs, tmp_path, workers=2, progress=False, on_result=stop)
    # all but the first and those the pool had already handed to its workers (a few per worker)
    assert sum(cancelled) > len(specs) // 2
    assert len(_lines(tmp_path / RESULTS)) == 1
