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
from uamcts.agent.evaluation import (REJECTED, RESULTS, EpisodeSpec, ResultsStore, episode_key,
                                     make_specs, parse_seeds, read_rows, run_spec, sweep)
from uamcts.errors import BackendError, ConfigError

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
    assert EpisodeSpec("T2", "wm", 3, "x").name == "T2_wm_3_reworded-11f6ad8e"
    # every rewording its own file, a suite's task id a file name
    assert EpisodeSpec("T2", "wm", 3, "y").name != EpisodeSpec("T2", "wm", 3, "x").name
    assert EpisodeSpec("unseen/U01", "wm", 3).name == "unseen__U01_wm_3"


def test_make_specs_runs_every_rewording_of_a_task():
    specs = make_specs(["T2"], ["wm"], [0], {"T2": ["one", "two"]})
    assert [s.instruction for s in specs] == [None, "one", "two"]


def test_episode_key():
    assert episode_key("T1", "wm", "3", "abc") == ("T1", "wm", 3, "abc", "")
    assert episode_key("T1", "wm", 3, "abc", None) == episode_key("T1", "wm", 3, "abc", "")
    assert episode_key("T1", "wm", 3, "abc", "x") != episode_key("T1", "wm", 3, "abc")


# -- ResultsStore ----------------------------------------------------------------------------
def _row(seed, task="T1", method="wm", h="h1", **kw):
    return {"task": task, "method": method, "seed": seed, "config_hash": h, "success": False,
            "steps": 3, "simulations": 24, "violations": 0, "feasibility_violations": 0,
            "end_reason": "step_limit", "wall_time_s": 0.5, "reworded_instruction": None, **kw}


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


def test_a_torn_last_line_is_set_aside_and_cut(tmp_path, capsys):
    s = ResultsStore(tmp_path)
    s.append(_row(0))
    s.append(_row(1))
    whole = s.path.read_bytes()
    line = json.dumps(_row(2), sort_keys=True).encode()
    with open(s.path, "ab") as f:
        f.write(line[: len(line) // 2])  # a kill inside the write
    t = ResultsStore(tmp_path)
    assert [r["seed"] for r in t.load()] == [0, 1]
    assert s.path.read_bytes() == whole  # the torn tail is cut away: appends stay line-aligned
    rejected = _lines(tmp_path / REJECTED)
    assert len(rejected) == 1 and rejected[0]["line_no"] == 3
    assert rejected[0]["reason"].startswith("torn last line")
    assert rejected[0]["line"] == line[: len(line) // 2].decode()  # not silently lost
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1 unreadable or invalid line" in err[0] and REJECTED in err[0]
    t.append(_row(2))
    assert [r["seed"] for r in _lines(s.path)] == [0, 1, 2]


def test_a_whole_last_row_without_its_newline_is_kept(tmp_path, capsys):
    s = ResultsStore(tmp_path)
    s.append(_row(0))
    with open(s.path, "ab") as f:
        f.write(json.dumps(_row(1), sort_keys=True).encode())  # a file edited by hand
    t = ResultsStore(tmp_path)
    assert [r["seed"] for r in t.load()] == [0, 1]
    assert s.path.read_bytes().endswith(b"}\n") and not (tmp_path / REJECTED).exists()
    assert capsys.readouterr().err == ""
    t.append(_row(2))
    assert [r["seed"] for r in _lines(s.path)] == [0, 1, 2]


BAD_LINES = [b"\n", b"{not json\n", b'{"task": "T1", "method": "wm", "config_hash": "h1"}\n',
             json.dumps(_row(7, simulations=-3)).encode() + b"\n",
             json.dumps(_row(8)).replace('"wall_time_s": 0.5', '"wall_time_s": NaN').encode() + b"\n",
             json.dumps({**_row(9), "seed": "9"}).encode() + b"\n", b"[1, 2, 3]\n"]


def test_invalid_lines_anywhere_are_set_aside_and_every_valid_row_kept(tmp_path, capsys):
    good = [json.dumps(_row(i), sort_keys=True).encode() + b"\n" for i in range(4)]
    # bad lines at the top, between the rows and at the end
    data = BAD_LINES[0] + good[0] + BAD_LINES[1] + BAD_LINES[2] + good[1] + BAD_LINES[3] \
        + good[2] + BAD_LINES[4] + BAD_LINES[5] + good[3] + BAD_LINES[6]
    (tmp_path / RESULTS).write_bytes(data)
    s = ResultsStore(tmp_path)
    assert [r["seed"] for r in s.load()] == [0, 1, 2, 3]
    assert (tmp_path / RESULTS).read_bytes() == b"".join(good)  # rewritten: valid rows only
    rejected = _lines(tmp_path / REJECTED)
    assert [r["line"].encode() + b"\n" for r in rejected] == BAD_LINES
    reasons = [r["reason"] for r in rejected]
    assert reasons[0] == "blank line" and reasons[1].startswith("not JSON")
    assert "seed: missing" in reasons[2] and "simulations" in reasons[3]
    assert "NaN" in reasons[4] and "seed" in reasons[5] and "not a JSON object" in reasons[6]
    assert all(r["file"] == RESULTS and r["set_aside"] for r in rejected)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "7 unreadable or invalid lines" in err[0] and "4 rows kept" in err[0]
    # the next load finds a clean file: nothing more set aside, nothing said
    assert [r["seed"] for r in ResultsStore(tmp_path).load()] == [0, 1, 2, 3]
    assert len(_lines(tmp_path / REJECTED)) == 7 and capsys.readouterr().err == ""


def test_a_read_only_load_skips_bad_lines_and_leaves_the_file(tmp_path, capsys):
    data = b"\n" + json.dumps(_row(0)).encode() + b"\n{bad\n" + json.dumps(_row(1)).encode() + b"\n"
    (tmp_path / RESULTS).write_bytes(data)
    rows = ResultsStore(tmp_path).load(repair=False)
    assert [r["seed"] for r in rows] == [0, 1]
    assert (tmp_path / RESULTS).read_bytes() == data and not (tmp_path / REJECTED).exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 unreadable or invalid lines" in err[0] and "skipped" in err[0]


def test_read_rows_validates_the_gzipped_copy_too(tmp_path, capsys):
    import gzip

    data = json.dumps(_row(0)).encode() + b"\n" + json.dumps(_row(1, steps=-1)).encode() + b"\n" \
        + json.dumps(_row(2)).encode() + b"\n"
    (tmp_path / (RESULTS + ".gz")).write_bytes(gzip.compress(data))
    assert [r["seed"] for r in read_rows(tmp_path)] == [0, 2]
    err = capsys.readouterr().err
    assert "line 2: steps" in err and len(err.strip().splitlines()) == 1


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
    assert (tmp_path / "episodes" / f"{EpisodeSpec('T2', 'wm', 0, 'heat it').name}.jsonl").is_file()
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


# -- resuming past damaged lines ------------------------------------------------------------
def test_a_blank_line_at_the_top_of_a_finished_sweep_reruns_nothing(serial, tmp_path, capsys):
    """The first line of a finished directory damaged: before, the rerun stopped reading there,
    cut the file to nothing and ran every episode again."""
    out, rep = serial
    d = tmp_path / "blank"
    d.mkdir()
    rows = (out / RESULTS).read_bytes()
    (d / RESULTS).write_bytes(b"\n" + rows)
    seen = []
    again = sweep(CFG, SPECS, d, workers=1, progress=False, on_result=seen.append)
    assert again.ran == 0 and again.skipped == len(SPECS) and seen == []
    assert (d / RESULTS).read_bytes() == rows
    assert [r["reason"] for r in _lines(d / REJECTED)] == ["blank line"]
    assert _comparable(again.rows) == _comparable(rep.rows)
    err = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(err) == 1 and "1 unreadable or invalid line (line 1: blank line)" in err[0]


def test_every_row_a_sweep_writes_is_valid(serial):
    from uamcts.agent.rows import row_problem

    out, _rep = serial
    assert [row_problem(r) for r in _lines(out / RESULTS)] == [None] * len(SPECS)


# -- backend errors ---------------------------------------------------------------------------
def test_a_backend_error_ends_its_episode_as_a_row_not_the_sweep(tmp_path, monkeypatch):
    """An episode whose backend raised (with strict_backends, a refused fallback) is recorded
    as failed with end_reason backend_error and the message; the other episodes run; the next
    sweep runs it again and its new row supersedes the error's."""
    from uamcts.agent import evaluation
    from uamcts.agent.episode import Agent
    from uamcts.agent.rows import row_problem

    real = Agent.run_episode

    def flaky(self, task, seed, **kw):
        if seed == 1:
            raise BackendError("prior endpoint http://127.0.0.1:9/v1: connection refused")
        return real(self, task, seed, **kw)

    monkeypatch.setattr(Agent, "run_episode", flaky)
    monkeypatch.setattr(evaluation, "_AGENTS", {})
    specs = make_specs(["T2"], ["wm"], [0, 1, 2])
    rep = sweep(CFG, specs, tmp_path, workers=1, progress=False)
    assert rep.ran == 3
    by_seed = {r["seed"]: r for r in _lines(tmp_path / RESULTS)}
    bad = by_seed[1]
    assert bad["end_reason"] == "backend_error" and bad["success"] is False
    assert bad["error"] == ("BackendError: prior endpoint http://127.0.0.1:9/v1: "
                            "connection refused")
    assert bad["steps"] == 0 and bad["config_hash"] == CFG.replace(method="wm").config_hash()
    assert row_problem(bad) is None
    assert "backend_error" not in {by_seed[0]["end_reason"], by_seed[2]["end_reason"]}
    assert _lines(tmp_path / "episodes" / "T2_wm_1.jsonl") == []
    # the backend is back: only the episode that failed runs again, and its row counts
    monkeypatch.setattr(Agent, "run_episode", real)
    again = sweep(CFG, specs, tmp_path, workers=1, progress=False)
    assert again.ran == 1 and again.skipped == 2
    assert {r["seed"]: r["end_reason"] != "backend_error" for r in again.rows} == {
        0: True, 1: True, 2: True}
    assert len(_lines(tmp_path / RESULTS)) == 4  # the error's row stays on file, superseded
    assert [r["seed"] for r in ResultsStore(tmp_path).load()] == [0, 1, 2]
    assert sweep(CFG, specs, tmp_path, workers=1, progress=False).ran == 0


def test_the_first_row_counts_but_a_backend_errors_row_is_superseded(tmp_path):
    s = ResultsStore(tmp_path)
    s.append(_row(0, end_reason="backend_error", error="BackendError: x"))
    assert not s.done(_key(_row(0)))
    s.append(_row(0, v=1))
    s.append(_row(0, v=2))  # a finished episode is never written again
    assert [r.get("v") for r in ResultsStore(tmp_path).load()] == [1]
    assert len(_lines(s.path)) == 2


# -- one sweep per directory --------------------------------------------------------------------
HOLD = """
import sys, time
from uamcts.agent.dirlock import hold_directory
with hold_directory(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


@pytest.fixture
def held_dir(tmp_path):
    """A directory whose lock another process holds; yields (dir, that process's pid)."""
    d = tmp_path / "busy"
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], env=_env(), stdout=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        assert p.stdout.readline().strip() == "held"
        yield d, p.pid
    finally:
        p.kill()
        p.wait(timeout=30)


def test_a_second_sweep_on_a_held_directory_fails_at_once_naming_the_holder(held_dir):
    from uamcts.agent.dirlock import DirectoryBusyError

    d, pid = held_dir
    t0 = time.monotonic()
    with pytest.raises(DirectoryBusyError, match=f"process {pid} is running a sweep there"):
        sweep(CFG, SPECS[:1], d, workers=1, progress=False)
    assert time.monotonic() - t0 < 5 and not (d / RESULTS).exists()


def test_the_lock_is_released_with_its_holder_and_reentrant_in_one_process(tmp_path):
    from uamcts.agent.dirlock import PID, hold_directory, holder_pid

    d = tmp_path / "d"
    with hold_directory(d):
        assert holder_pid(d) == os.getpid()
        with hold_directory(d):  # the command holds it, and sweep() takes it again
            pass
        assert holder_pid(d) == os.getpid()
    assert not (d / PID).exists()
    # a holder killed outright leaves no stale lock: the OS released it
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(d)], env=_env(), stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "held"
    p.kill()
    p.wait(timeout=30)
    with hold_directory(d):
        assert holder_pid(d) == os.getpid()


def test_a_start_that_cannot_be_built_is_a_failed_row_and_the_sweep_goes_on(tmp_path):
    # a suite task whose goal holds in every start the sampler can draw: SceneError at reset
    suite = tmp_path / "suite.json"
    suite.write_text(json.dumps({"tasks": [
        {"id": "met", "instruction": "close the fridge", "goal": ["not open(fridge)"]}]}))
    bad = f"{suite}/met"
    specs = make_specs([bad, "T2"], ["wm"], [0])
    rep = sweep(CFG, specs, tmp_path / "out", workers=1, progress=False)
    rows = {r["task"]: r for r in rep.rows}
    assert rows[bad]["end_reason"] == "scene_error" and not rows[bad]["success"]
    assert "already holds" in rows[bad]["error"]
    assert rows["T2"]["end_reason"] != "scene_error"
    # finished: a second sweep runs nothing again
    assert sweep(CFG, specs, tmp_path / "out", workers=1, progress=False).ran == 0
