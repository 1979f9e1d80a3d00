"""The Table I sweep: a fixed list of seeded episodes, run serially, in worker processes or as Ray
tasks, recorded in ``DIR/results.jsonl`` so that a rerun resumes where the last one stopped.

Files in DIR:

- ``results.jsonl``: one finished episode per line (its task, method, seed, success, simulations,
  violations, steps, backends, config hash, the code that ran it, ...; the schema is
  :mod:`uamcts.agent.rows`). Only the parent process writes it, holding the directory's lock
  (:mod:`uamcts.agent.dirlock`), one line per ``write`` on an ``O_APPEND`` descriptor followed
  by ``fsync``: a SIGKILL loses at most the episodes in flight. An episode already recorded is
  never run or written again (one that ended on a backend error is run again);
- ``results.rejected.jsonl``: the lines of results.jsonl that were no row (a torn last line
  from a kill, a blank or damaged line, a row with a missing or ill-typed field), each with its
  line number, the reason and the line itself, set aside by the next sweep, which rewrites
  results.jsonl atomically with the valid rows only; every valid row is kept wherever it
  stands, and the readers (``uamcts report``, ``compare``, ``trend``) skip such lines with one
  warning;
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
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from uamcts.agent.config import AgentConfig
from uamcts.agent.rows import BACKEND_ERROR, Rejected, rejection_summary, split_lines
from uamcts.errors import BackendError, ConfigError, SceneError, UamctsError
from uamcts.provenance import code_label
from uamcts.threads import limit_for_this_process, one_thread

RESULTS = "results.jsonl"
#: the end of an episode whose start could not be built (a recorded failure, not a crash)
SCENE_ERROR = "scene_error"
#: where the lines of results.jsonl that are no row go (each with its reason and the line)
REJECTED = "results.rejected.jsonl"


@dataclass(frozen=True)
class EpisodeSpec:
    task: str
    method: str
    seed: int
    instruction: str | None = None

    @property
    def name(self) -> str:
        tag = ""
        if self.instruction is not None:
            # one task may have several rewordings: each its own trace file
            import hashlib

            tag = "_reworded-" + hashlib.sha1(self.instruction.encode()).hexdigest()[:8]
        # a suite's task id (unseen/U01) is no file name
        return f"{self.task.replace('/', '__')}_{self.method}_{self.seed}{tag}"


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
    """``DIR/results.jsonl``: load what is finished, append what finishes (see the module doc).

    Every line is checked against the row schema (:mod:`uamcts.agent.rows`); a line that is no
    row (unreadable, torn, or a row with a missing or ill-typed field) never hides the rows
    after it. Of duplicate rows the first counts, except that a row which ended on a backend
    error (``end_reason`` ``"backend_error"``) is no finished episode: the episode runs again
    on the next sweep, and its new row supersedes the error's.
    """

    def __init__(self, directory: str | os.PathLike):
        self.dir = Path(directory)
        self.path = self.dir / RESULTS
        self.rejected_path = self.dir / REJECTED
        self.rows: list[dict[str, Any]] = []
        self.keys: set[tuple] = set()
        self.rejected: list[Rejected] = []
        self._by_key: dict[tuple, dict[str, Any]] = {}

    def load(self, repair: bool = True, warn: bool = True) -> list[dict[str, Any]]:
        """Every valid row (of duplicates, the one the class doc says), wherever it stands.

        With ``repair`` (a sweep resuming, holding the directory's lock) the lines that are no
        row are appended to ``results.rejected.jsonl`` (each with its line number, the reason
        and the line itself) and ``results.jsonl`` is rewritten, atomically, with the valid
        lines only, so that appends stay line-aligned; without it (a report, a comparison) the
        file is only read. ``warn``: one line on stderr says how many lines were set aside."""
        if not self.path.exists():
            self._take(b"")
            return self.rows
        data = self.path.read_bytes()
        good = self._take(data)
        clean = b"".join(line for _row, line in good)
        if repair and clean != data:
            # the rejected lines first: a crash between the two steps leaves them in both files
            # (set aside twice on the next load), never in neither
            if self.rejected:
                stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
                append_lines(self.rejected_path,
                             [{**r.to_dict(), "file": RESULTS, "set_aside": stamp}
                              for r in self.rejected])
            write_bytes_atomic(self.path, clean)
        if warn and self.rejected:
            where = (f"moved to {self.rejected_path}" if repair else
                     f"skipped (`uamcts eval` on this directory moves them to {REJECTED})")
            print(f"uamcts: warning: {self.path}: {rejection_summary(self.rejected)} {where}; "
                  f"{len(good)} rows kept", file=sys.stderr)
        return self.rows

    def load_bytes(self, data: bytes, source: str | os.PathLike, warn: bool = True) -> list[dict[str, Any]]:
        """:meth:`load` (read only) of a results file's contents held elsewhere (a gzipped copy)."""
        good = self._take(data)
        if warn and self.rejected:
            print(f"uamcts: warning: {source}: {rejection_summary(self.rejected)} skipped; "
                  f"{len(good)} rows kept", file=sys.stderr)
        return self.rows

    def _take(self, data: bytes) -> list[tuple[dict[str, Any], bytes]]:
        """Forget what was loaded, then remember the valid rows of ``data``; returns them with
        their lines (:func:`uamcts.agent.rows.split_lines`)."""
        self.rows, self.keys, self._by_key = [], set(), {}
        good, self.rejected = split_lines(data)
        for row, _line in good:
            self._remember(row)
        return good

    @staticmethod
    def key(row: dict[str, Any]) -> tuple:
        return episode_key(row["task"], row["method"], row["seed"], row["config_hash"],
                           row.get("reworded_instruction"))

    def _remember(self, row: dict[str, Any]) -> None:
        key = self.key(row)
        old = self._by_key.get(key)
        if old is None:
            self.keys.add(key)
            self._by_key[key] = row
            self.rows.append(row)
        elif _supersedes(row, old):
            self.rows[next(i for i, r in enumerate(self.rows) if r is old)] = row
            self._by_key[key] = row

    def done(self, key: tuple) -> bool:
        row = self._by_key.get(key)
        return row is not None and row.get("end_reason") != BACKEND_ERROR

    def append(self, row: dict[str, Any]) -> None:
        old = self._by_key.get(self.key(row))
        if old is not None and not _supersedes(row, old):
            return
        append_line(self.path, row)
        self._remember(row)


def _supersedes(new: dict[str, Any], old: dict[str, Any]) -> bool:
    """A finished episode's row replaces one that ended on a backend error; nothing else is
    replaced (the first of duplicates counts)."""
    return old.get("end_reason") == BACKEND_ERROR and new.get("end_reason") != BACKEND_ERROR


def read_rows(directory: str | os.PathLike) -> list[dict[str, Any]]:
    """The finished episodes of a sweep directory: its ``results.jsonl``, or the gzipped copy
    ``benchmarks/results/`` keeps (``results.jsonl.gz``), read as :meth:`ResultsStore.load`
    reads (lines that are no row skipped with one warning; nothing written). A directory with
    neither, or with no finished episode, is a ConfigError."""
    import gzip
    import zlib

    directory = Path(directory)
    gz = directory / (RESULTS + ".gz")
    store = ResultsStore(directory)
    if (directory / RESULTS).is_file():
        rows = store.load(repair=False)
    elif gz.is_file():
        try:
            data = gzip.decompress(gz.read_bytes())
        except (OSError, EOFError, zlib.error) as err:
            raise ConfigError(f"{gz}: not a readable gzip file ({err})") from None
        rows = store.load_bytes(data, gz)
    else:
        raise ConfigError(f"{directory}: no {RESULTS} (or {RESULTS}.gz) here; each DIR must be a "
                          "directory written by `uamcts eval --out DIR`")
    if not rows:
        raise ConfigError(f"{directory}: holds no finished episode")
    return rows


def append_line(path: Path, obj: Any) -> None:
    """``obj`` as one JSON line, in one ``write`` on an ``O_APPEND`` descriptor, then ``fsync``:
    a kill leaves either the whole line or a torn tail that :meth:`ResultsStore.load` sets aside."""
    append_lines(path, [obj])


def append_lines(path: Path, objs: Sequence[Any]) -> None:
    """:func:`append_line` of several objects, in one ``write``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = "".join(json.dumps(o, sort_keys=True, default=_json_default) + "\n" for o in objs)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        _write_all(fd, data.encode("utf-8", "surrogateescape"))
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` in one rename, synced first: a kill leaves the old file or
    the new one, never a mix (the rows of a results file are never lost to a rewrite)."""
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        _write_all(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)  # the rename itself
    finally:
        os.close(dfd)


def _json_default(x: Any):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def write_atomic(path: Path, text: str) -> None:
    """``text`` into ``path`` through a temporary file beside it, removed if the write fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# -- running one episode (in whatever process) ---------------------------------------------------
_AGENTS: dict[str, Any] = {}


def run_spec(config: AgentConfig, spec: EpisodeSpec) -> dict[str, Any]:
    """Run one episode and return its result as a dict (trace included); agents are cached per
    process by configuration so that models load once per worker.

    A backend that raises (:class:`uamcts.errors.BackendError`: an endpoint gone, or with
    ``strict_backends`` a fallback the agent refused) ends that episode, not the sweep: its
    row says ``end_reason: "backend_error"`` with the error's message, and the next sweep on
    the directory runs it again (:class:`ResultsStore`)."""
    from uamcts.agent.episode import Agent

    cfg = config.replace(method=spec.method)
    key = cfg.config_hash()
    t0 = time.perf_counter()
    agent = _AGENTS.get(key)
    try:
        if agent is None:
            agent = _AGENTS[key] = Agent(cfg)
        result = agent.run_episode(spec.task, spec.seed, instruction=spec.instruction)
    except BackendError as err:
        # the agent may be mid-episode with a half-used backend: the next episode builds afresh
        failed = _AGENTS.pop(key, None)
        backends = {}
        if failed is not None:
            backends = failed.backends()
            failed.close()
        return backend_error_row(cfg, spec, err, backends, time.perf_counter() - t0)
    except SceneError as err:
        # a start the physics kitchen cannot build for this task and seed (every redraw failed):
        # deterministic, so the episode is finished, failed, and the sweep goes on
        row = backend_error_row(cfg, spec, err, agent.backends() if agent else {},
                                time.perf_counter() - t0)
        row["end_reason"] = SCENE_ERROR
        return row
    d = result.to_dict(trace=True)
    d["reworded_instruction"] = spec.instruction
    if "/" in spec.task:
        d["suite"] = spec.task.rpartition("/")[0]
    return d


def backend_error_row(cfg: AgentConfig, spec: EpisodeSpec, err: BaseException,
                      backends: dict[str, Any], wall_time_s: float) -> dict[str, Any]:
    """The row of an episode that an error ended before or during its run: failed, nothing
    executed, the error's message in ``error`` (the fields of every row, so every reader takes
    it as it is)."""
    from uamcts.domain.tasks import get_task

    task = get_task(spec.task)
    return {
        "task": spec.task, "method": spec.method, "seed": int(spec.seed), "success": False,
        "steps": 0, "simulations": 0, "violations": 0, "feasibility_violations": 0,
        "violation_kinds": {}, "end_reason": BACKEND_ERROR,
        "error": f"{type(err).__name__}: {err}",
        "wall_time_s": float(wall_time_s), "plan_wall_s": 0.0, "exec_wall_s": 0.0,
        "sim_time_s": 0.0, "world": cfg.world, "layout": cfg.layout, "robot": cfg.robot,
        "instruction": spec.instruction or task.instruction, "backends": backends,
        "config_hash": cfg.config_hash(), "trace": [],
        "reworded_instruction": spec.instruction,
    }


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
    """Run every spec not yet in ``out_dir/results.jsonl``; return all rows of this sweep.

    The directory's lock (:mod:`uamcts.agent.dirlock`) is held throughout: a second sweep on
    the same directory fails at once (:class:`uamcts.agent.dirlock.DirectoryBusyError`)."""
    from uamcts.agent.dirlock import hold_directory

    with hold_directory(out_dir):
        return _sweep_locked(config, specs, out_dir, workers=workers, ray_address=ray_address,
                             use_ray=use_ray, progress=progress, on_result=on_result)


def _sweep_locked(config, specs, out_dir, *, workers, ray_address, use_ray, progress,
                  on_result) -> SweepReport:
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
    rows = [r for r in store.rows if store.key(r) in wanted]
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
               instructions: dict[str, str | list[str]] | None = None) -> list[EpisodeSpec]:
    """Episodes in a fixed order (seed-major, so that a partial sweep covers every cell);
    ``instructions`` adds, per task, an episode for each rewording (a text or a list)."""
    tasks, methods, seeds = list(tasks), list(methods), list(seeds)
    specs = [EpisodeSpec(t, m, s) for s in seeds for t in tasks for m in methods]
    if instructions:
        texts = {t: [v] if isinstance(v, str) else list(v) for t, v in instructions.items()}
        specs += [EpisodeSpec(t, m, s, text) for s in seeds for t in tasks
                  for text in texts.get(t, ()) for m in methods]
    return specs


__all__ = ["append_line", "read_rows", "EpisodeSpec", "ResultsStore", "SweepReport", "connect_ray", "make_specs",
           "parse_seeds", "run_spec", "sweep"]
