"""The Table I sweep: a fixed list of seeded episodes, run serially, in worker processes or as Ray
tasks, recorded in ``DIR/results.jsonl`` so that a rerun resumes where the last one stopped.

Files in DIR:

- ``results.jsonl``: one finished episode per line (its task, method, seed, success, simulations,
  violations, steps, backends, config hash, the code that ran it, ...). Only the parent process writes it, one line per
  ``write`` on an ``O_APPEND`` descriptor followed by ``fsync``: a SIGKILL loses at most the
  episodes in flight. A torn last line (a kill inside the write) is ignored and cut away on the
  next run; an episode already recorded is never run or written again;
- ``episodes/<task>_<method>_<seed>.jsonl``: the step-by-step trace of each episode (written
  before its results line, by an atomic rename);
- ``config.json``: the resolved configuration of the sweep (its last invocation), and
  ``invocations.jsonl``: one line per invocation (time, command, code version, machine);
- ``table.md``, ``table.csv``, ``*.png``: the report (:mod:`uamcts.agent.report`).

Seeds are fixed per episode and nothing carries over between episodes, so serial, process and
Ray runs give the same results (tested).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uamcts.agent.config import AgentConfig
from uamcts.errors import ConfigError, UamctsError
from uamcts.provenance import code_label
from uamcts.threads import limit_for_this_process, one_thread

RESULTS = "results.jsonl"


@dataclass(frozen=True)
class EpisodeSpec:
    task: str
    method: str
    seed: int
    instruction: str | None = None

    @property
    def name(self) -> str:
        tag = "" if self.instruction is None else "_reworded"
        return f"{self.task}_{self.method}_{self.seed}{tag}"


def episode_key(task: str, method: str, seed: int, config_hash: str,
                instruction: str | None = None) -> tuple:
    return (task, method, int(seed), config_hash, instruction or "")


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"3"`` or ``"0,2,5-7"`` -> a sorted list of distinct seeds."""
    out: set[int] = set()
    try:
        for part in str(text).split(","):
            part = part.strip()
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.update(range(lo, hi + 1))
            else:
                out.add(int(part))
    except ValueError:
        raise ConfigError(f"--seeds must look like 0-9 or 0,2,5-7 (non-negative integers), "
                          f"got {text!r}") from None
    if not out or min(out) < 0:
        raise ConfigError(f"--seeds must name non-negative integers, got {text!r}")
    return sorted(out)


class ResultsStore:
    """``DIR/results.jsonl``: load what is finished, append what finishes (see the module doc)."""

    def __init__(self, directory: str | os.PathLike):
        self.dir = Path(directory)
        self.path = self.dir / RESULTS
        self.rows: list[dict[str, Any]] = []
        self.keys: set[tuple] = set()

    def load(self, cut_torn_tail: bool = True) -> list[dict[str, Any]]:
        """Every complete line's row (the first of duplicates). A torn last line is ignored, and
        cut from the file unless ``cut_torn_tail`` is False (a report only reads)."""
        self.rows, self.keys = [], set()
        if not self.path.exists():
            return self.rows
        data = self.path.read_bytes()
        good = 0
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # a torn last line: the episode was in flight
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                break
            self._remember(row)
            good += len(line)
        if good != len(data) and cut_torn_tail:
            with open(self.path, "r+b") as f:  # cut the torn tail so appends stay line-aligned
                f.truncate(good)
        return self.rows

    def _remember(self, row: dict[str, Any]) -> None:
        key = episode_key(row["task"], row["method"], row["seed"], row["config_hash"],
                          row.get("reworded_instruction"))
        if key not in self.keys:
            self.keys.add(key)
            self.rows.append(row)

    def done(self, key: tuple) -> bool:
        return key in self.keys

    def append(self, row: dict[str, Any]) -> None:
        key = episode_key(row["task"], row["method"], row["seed"], row["config_hash"],
                          row.get("reworded_instruction"))
        if key in self.keys:
            return
        append_line(self.path, row)
        self._remember(row)


def read_rows(directory: str | os.PathLike) -> list[dict[str, Any]]:
    """The finished episodes of a sweep directory: its ``results.jsonl``, or the gzipped copy
    ``benchmarks/results/`` keeps (``results.jsonl.gz``); a torn last line is skipped. A
    directory with neither, or with no finished episode, is a ConfigError."""
    import gzip
    import zlib

    directory = Path(directory)
    gz = directory / (RESULTS + ".gz")
    if (directory / RESULTS).is_file():
        rows = ResultsStore(directory).load(cut_torn_tail=False)
    elif gz.is_file():
        try:
            data = gzip.decompress(gz.read_bytes())
        except (OSError, EOFError, zlib.error) as err:
            raise ConfigError(f"{gz}: not a readable gzip file ({err})") from None
        rows = []
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # a torn last line, as ResultsStore reads it
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                break
    else:
        raise ConfigError(f"{directory}: no {RESULTS} (or {RESULTS}.gz) here; each DIR must be a "
                          "directory written by `uamcts eval --out DIR`")
    if not rows:
        raise ConfigError(f"{directory}: holds no finished episode")
    return rows


def append_line(path: Path, obj: Any) -> None:
    """``obj`` as one JSON line, in one ``write`` on an ``O_APPEND`` descriptor, then ``fsync``:
    a kill leaves either the whole line or a torn tail that :meth:`ResultsStore.load` cuts."""
    path.parent.mkdir(parents=True, exist_ok=True)
    line = (json.dumps(obj, sort_keys=True, default=_json_default) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def _json_default(x: Any):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


# -- running one episode (in whatever process) ---------------------------------------------------
_AGENTS: dict[str, Any] = {}


def run_spec(config: AgentConfig, spec: EpisodeSpec) -> dict[str, Any]:
    """Run one episode and return its result as a dict (trace included); agents are cached per
    process by configuration so that models load once per worker."""
    from uamcts.agent.episode import Agent

    cfg = config.replace(method=spec.method)
    key = cfg.config_hash()
    agent = _AGENTS.get(key)
    if agent is None:
        agent = _AGENTS[key] = Agent(cfg)
    result = agent.run_episode(spec.task, spec.seed, instruction=spec.instruction)
    d = result.to_dict(trace=True)
    d["reworded_instruction"] = spec.instruction
    return d


def _worker_init() -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    # one thread per worker: the workers are the parallelism. numpy is already loaded here (this
    # module imports it before the initializer runs), so setting the environment variables alone
    # left every worker with two spinning OpenBLAS threads (see uamcts.threads)
    limit_for_this_process(1)


#: how often a pool worker checks that the sweep that started it is still alive
PARENT_CHECK_S = 0.5


def _pool_worker_init(parent: int) -> None:
    """A process-pool worker: the Ray-free setup, and an exit when its parent dies.

    A killed sweep (SIGKILL, or SIGTERM, whose default action skips every cleanup) leaves its
    spawned workers running their episode, and those already queued, with nobody to take the
    results; they would hold both cores for minutes. A daemon thread notices the parent is gone
    (the worker was re-parented) and ends the process: only the episodes in flight are lost.
    """
    import threading

    # ``parent`` comes from the sweep itself: a parent that died while this worker was still
    # starting must not be mistaken for init (the watch starts before the slow imports)
    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(PARENT_CHECK_S)

    threading.Thread(target=watch, name="uamcts-parent-watch", daemon=True).start()
    _worker_init()


def _run_spec_in_worker(config: AgentConfig, spec: EpisodeSpec) -> dict[str, Any]:
    return run_spec(config, spec)


# -- the sweep -----------------------------------------------------------------------------------
@dataclass
class SweepReport:
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    wall_time_s: float


def sweep(config: AgentConfig, specs: Sequence[EpisodeSpec], out_dir: str | os.PathLike, *,
          workers: int = 1, ray_address: str | None = None, use_ray: bool = False,
          progress: bool = True, on_result: Callable[[dict], None] | None = None) -> SweepReport:
    """Run every spec not yet in ``out_dir/results.jsonl``; return all rows of this sweep."""
    store = ResultsStore(out_dir)
    store.load()
    hashes = {m: config.replace(method=m).config_hash() for m in {s.method for s in specs}}
    todo = [s for s in specs
            if not store.done(episode_key(s.task, s.method, s.seed, hashes[s.method], s.instruction))]
    skipped = len(specs) - len(todo)
    t0 = time.perf_counter()
    bar = _progress(len(specs), skipped, progress)
    code = code_label()  # which code ran each episode: a resumed table may span commits

    def finish(row: dict[str, Any]) -> None:
        trace = row.pop("trace", [])
        row["code"] = code
        name = EpisodeSpec(row["task"], row["method"], row["seed"],
                           row.get("reworded_instruction")).name
        write_atomic(store.dir / "episodes" / f"{name}.jsonl",
                     "".join(json.dumps(s, default=_json_default) + "\n" for s in trace))
        store.append(row)
        if on_result is not None:
            on_result(row)
        bar.set_postfix_str(f"{row['task']} {row['method']} s{row['seed']}: "
                            f"{'ok' if row['success'] else row['end_reason']}")
        bar.update(1)

    try:
        if use_ray:
            _sweep_ray(config, todo, finish, ray_address)
        elif workers <= 1:
            with one_thread():  # the workers' thread count, so that serial gives their results
                for spec in todo:
                    finish(run_spec(config, spec))
        else:
            _sweep_processes(config, todo, finish, workers)
    finally:
        bar.close()
    wanted = {episode_key(s.task, s.method, s.seed, hashes[s.method], s.instruction) for s in specs}
    rows = [r for r in store.rows
            if episode_key(r["task"], r["method"], r["seed"], r["config_hash"],
                           r.get("reworded_instruction")) in wanted]
    return SweepReport(rows, len(todo), skipped, time.perf_counter() - t0)


def _progress(total: int, done: int, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=done, unit="episode", disable=not enabled,
                dynamic_ncols=True, smoothing=0.1)


def _sweep_processes(config, todo, finish, workers: int) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # fresh interpreters: no GL or torch state forked
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_pool_worker_init, initargs=(os.getpid(),)) as pool:
        pending = {pool.submit(_run_spec_in_worker, config, s) for s in todo}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    finish(f.result())
        except BaseException:
            # an episode raised (or the user interrupted): the queued episodes are cancelled, or
            # leaving the pool would run every one of them, hundreds, before the error is seen
            # (measured: ten minutes of a 1,000-episode sweep after one episode had failed);
            # the episodes in flight finish, and every finished one is already written
            for f in pending:
                f.cancel()
            raise


def connect_ray(address: str | None):
    """Start a local Ray on loopback (``address`` None or "local") or join ``address``; a clear
    error before any episode if Ray is missing or the address does not answer."""
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'uamcts[distributed]'") from None
    if ray.is_initialized():  # a session already connected in this process is reused
        return ray
    kwargs: dict[str, Any] = dict(ignore_reinit_error=True, log_to_driver=False,
                                  include_dashboard=False, logging_level="ERROR")
    if address not in (None, "", "local"):
        _check_reachable(address)
    try:
        if address in (None, "", "local"):
            ray.init(_node_ip_address="127.0.0.1", **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except Exception as err:  # noqa: BLE001 - Ray raises many kinds; all mean "cannot connect"
        raise UamctsError(f"cannot connect to the Ray cluster at {address!r}: "
                          f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    return ray


def _check_reachable(address: str, timeout_s: float = 3.0) -> None:
    """Fail fast on an address nothing answers at (``ray.init`` may retry for minutes)."""
    import socket

    target = address.split("://", 1)[-1]
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"--ray ADDRESS must be host:port (or 'local'), got {address!r}")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout_s):
            pass
    except OSError as err:
        raise UamctsError(f"cannot connect to the Ray cluster at {address!r}: {err}") from None


def _sweep_ray(config, todo, finish, address: str | None) -> None:
    ray = connect_ray(address)

    @ray.remote(num_cpus=1)
    def remote_episode(cfg, spec):
        _worker_init()
        return run_spec(cfg, spec)

    pending = [remote_episode.remote(config, s) for s in todo]
    while pending:
        try:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                finish(ray.get(ref))
        except BaseException:
            for ref in pending:  # as with processes: the queued episodes do not run on
                ray.cancel(ref)
            raise


def make_specs(tasks: Iterable[str], methods: Iterable[str], seeds: Iterable[int],
               instructions: dict[str, str] | None = None) -> list[EpisodeSpec]:
    """Episodes in a fixed order (seed-major, so that a partial sweep covers every cell)."""
    tasks, methods, seeds = list(tasks), list(methods), list(seeds)
    specs = [EpisodeSpec(t, m, s) for s in seeds for t in tasks for m in methods]
    if instructions:
        specs += [EpisodeSpec(t, m, s, instructions[t]) for s in seeds for t in tasks
                  for m in methods if t in instructions]
    return specs


__all__ = ["append_line", "read_rows", "EpisodeSpec", "ResultsStore", "SweepReport", "connect_ray", "make_specs",
           "parse_seeds", "run_spec", "sweep"]
