"""One sweep at a time per output directory: an exclusive lock on ``DIR/.lock`` for the whole of
``uamcts eval`` (writing config.json, resuming, every append, the report).

Two sweeps on one directory would each resume from the same rows, run the same episodes twice,
interleave their appends and overwrite each other's config.json. The lock is an OS lock
(``flock`` through the ``filelock`` package), so it is released when its holder exits however
it exits (a SIGKILL included): no stale lock to clean by hand. The holder writes its pid to
``DIR/.lock.pid`` beside it (the lock file itself cannot carry it: ``filelock`` truncates it on
every attempt to take it), and the second sweep names that pid in its one-line error.

Within one process the lock is re-entrant (:func:`hold_directory` inside :func:`hold_directory`
of the same directory): the command holds it from before config.json is written, and
:func:`uamcts.agent.evaluation.sweep`, which may also be called alone, holds it again.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from uamcts.errors import UamctsError

LOCK = ".lock"
PID = ".lock.pid"

# directory -> (the lock, how many hold it in this process)
_HELD: dict[Path, list] = {}


class DirectoryBusyError(UamctsError):
    """Another process holds the output directory's lock (another sweep is writing there)."""


def holder_pid(directory: str | os.PathLike) -> int | None:
    """The pid the lock's holder wrote, or None (none written, or unreadable)."""
    try:
        return int((Path(directory) / PID).read_text().strip())
    except (OSError, ValueError):
        return None


@contextmanager
def hold_directory(directory: str | os.PathLike) -> Iterator[Path]:
    """Hold ``directory``'s lock for the ``with`` block (creating the directory), or raise
    :class:`DirectoryBusyError` at once if another process holds it."""
    from filelock import FileLock, Timeout

    d = Path(directory).resolve()
    held = _HELD.get(d)
    if held is not None:
        held[1] += 1
        try:
            yield d
        finally:
            held[1] -= 1
        return
    d.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(d / LOCK), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        pid = holder_pid(d)
        who = f"process {pid}" if pid is not None else "another process"
        raise DirectoryBusyError(
            f"{directory} is in use: {who} is running a sweep there (lock {d / LOCK}); "
            "wait for it to finish, or give another --out") from None
    _HELD[d] = [lock, 1]
    try:
        (d / PID).write_text(f"{os.getpid()}\n")
        yield d
    finally:
        del _HELD[d]
        # the pid goes before the lock: whoever takes the lock next writes its own
        try:
            (d / PID).unlink()
        except OSError:
            pass
        lock.release()


__all__ = ["DirectoryBusyError", "LOCK", "PID", "hold_directory", "holder_pid"]
