"""The schema of a ``results.jsonl`` row: what every reader of a sweep (resume, ``uamcts report``,
``compare``, ``trend``) may rely on, checked in one place.

A row is what :class:`uamcts.agent.episode.EpisodeResult` writes without its trace, plus what the
sweep adds (``code``, ``reworded_instruction``). The *required* fields are those every reader
indexes directly (the metrics, the resume key, the episode match) and every kept row has had
since the first sweep; the *optional* ones are typed where present (rows written before
``code`` existed lack it; ``goal``, ``backend_usage``, ``suite``, ``error`` are newer). Unknown
extra fields are allowed: a newer writer must not make an older reader drop its rows.

:func:`row_problem` says what is wrong with a row (None: nothing); :func:`parse_line` turns one
line of the file into a row or a reason. Nothing here raises on a bad row: the readers keep the
good rows wherever they stand and set the bad lines aside (:class:`Rejected`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Callable

#: a check returns None when the value is acceptable, else what it should have been
Check = Callable[[Any], "str | None"]


def _str(v: Any) -> str | None:
    return None if isinstance(v, str) else "a string"


def _name(v: Any) -> str | None:
    return None if isinstance(v, str) and v.strip() else "a non-empty string"


def _opt_str(v: Any) -> str | None:
    return None if v is None or isinstance(v, str) else "a string or null"


def _bool(v: Any) -> str | None:
    return None if isinstance(v, bool) else "true or false"


def _count(v: Any) -> str | None:
    # bool is an int in Python; a row saying "simulations": true is as broken as a string
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 0 \
        else "an integer >= 0"


def _seconds(v: Any) -> str | None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
    return None if ok else "a finite number of seconds >= 0"


def _finite(v: Any) -> str | None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    return None if ok else "a finite number"


def _dict(v: Any) -> str | None:
    return None if isinstance(v, dict) else "an object"


def _or_null(check: Check) -> Check:
    """``check``, with null accepted too (an episode whose instruction was not understood has
    no goal, and so no goal to be correct)."""
    def checked(v: Any) -> str | None:
        wanted = None if v is None else check(v)
        return f"{wanted} or null" if wanted else None

    return checked


def _counts(v: Any) -> str | None:
    if not isinstance(v, dict) or any(_count(n) for n in v.values()):
        return "an object of counts (integers >= 0)"
    return None


def _usage(v: Any) -> str | None:
    """``backend_usage``: backend kind -> its usage; the counters the report sums are typed, the
    rest of each usage (``breaker_open_s``, whatever a backend adds) only needs to be JSON."""
    if not isinstance(v, dict) or not all(isinstance(u, dict) for u in v.values()):
        return "an object of backend kind -> usage object"
    for kind, usage in v.items():
        for key in ("calls", "backend_calls", "cache_hits", "fallbacks"):
            if key in usage and _count(usage[key]):
                return f"an object whose {kind}.{key} is an integer >= 0"
        if "fallback_reasons" in usage and _counts(usage["fallback_reasons"]):
            return f"an object whose {kind}.fallback_reasons is an object of counts"
        if "breaker_open_s" in usage and _seconds(usage["breaker_open_s"]):
            return f"an object whose {kind}.breaker_open_s is a number of seconds >= 0"
    return None


#: field -> check; a row lacking one of these is rejected
REQUIRED: dict[str, Check] = {
    "task": _name, "method": _name, "seed": _count, "config_hash": _name,
    "success": _bool, "end_reason": _name,
    "steps": _count, "simulations": _count, "violations": _count, "feasibility_violations": _count,
    "wall_time_s": _seconds,
}

#: field -> check, applied where the field is present
OPTIONAL: dict[str, Check] = {
    "violation_kinds": _counts,
    "plan_wall_s": _seconds, "exec_wall_s": _seconds, "sim_time_s": _seconds,
    "world": _str, "layout": _str, "robot": _str, "instruction": _str,
    "backends": _dict, "code": _str, "reworded_instruction": _opt_str,
    # written by the agent's goal grounding and backend accounting
    "goal": _or_null(_dict), "goal_confidence": _or_null(_finite),
    "goal_correct": _or_null(_bool), "grounder": _opt_str,
    "backend_usage": _usage, "suite": _opt_str,
    # an episode that ended on a backend error (end_reason "backend_error") says which
    "error": _str,
}

#: the end reason of an episode whose backend raised (:func:`uamcts.agent.evaluation.run_spec`)
BACKEND_ERROR = "backend_error"


def row_problem(row: Any) -> str | None:
    """What is wrong with ``row`` as a results row, in a few words naming the field; None if
    nothing is."""
    if not isinstance(row, dict):
        return f"not a JSON object but {type(row).__name__}"
    for name, check in REQUIRED.items():
        if name not in row:
            return f"{name}: missing"
        wanted = check(row[name])
        if wanted:
            return f"{name}: {_short(row[name])} is not {wanted}"
    for name, check in OPTIONAL.items():
        if name in row:
            wanted = check(row[name])
            if wanted:
                return f"{name}: {_short(row[name])} is not {wanted}"
    return None


def is_valid_row(row: Any) -> bool:
    return row_problem(row) is None


def _short(v: Any, limit: int = 40) -> str:
    text = json.dumps(v, default=str) if not isinstance(v, float) else repr(v)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _refuse_constant(name: str):
    # json.loads accepts NaN and Infinity, which no writer of rows produces and no reader can sum
    raise ValueError(f"{name} is not JSON")


def parse_line(line: bytes) -> tuple[dict[str, Any] | None, str | None]:
    """One line of ``results.jsonl`` (newline included or not) -> ``(row, None)`` or
    ``(None, reason)``."""
    if not line.strip():
        return None, "blank line"
    try:
        row = json.loads(line, parse_constant=_refuse_constant)
    except UnicodeDecodeError:
        return None, "not UTF-8 text"
    except ValueError as err:  # JSONDecodeError, and NaN / Infinity
        return None, f"not JSON ({str(err).split(':')[0]})"
    problem = row_problem(row)
    return (None, problem) if problem else (row, None)


@dataclass(frozen=True)
class Rejected:
    """A line of ``results.jsonl`` that is no row: where it stood, why, and the line itself (as
    text; undecodable bytes kept with ``surrogateescape``, so ``line.encode("utf-8",
    "surrogateescape")`` gives the original bytes back)."""

    line_no: int
    reason: str
    line: str

    def to_dict(self) -> dict[str, Any]:
        return {"line_no": self.line_no, "reason": self.reason, "line": self.line}


def split_lines(data: bytes) -> tuple[list[tuple[dict[str, Any], bytes]], list[Rejected]]:
    """The contents of a results file -> (``(row, its line)`` for each valid line, in file
    order; each rejected line). A last line without its newline is a row if it is whole and
    valid (a file edited by hand), rejected as torn otherwise (a sweep killed inside a write)."""
    good: list[tuple[dict[str, Any], bytes]] = []
    bad: list[Rejected] = []
    lines = data.splitlines(keepends=True)
    for i, line in enumerate(lines, 1):
        row, reason = parse_line(line)
        if row is not None:
            good.append((row, line if line.endswith(b"\n") else line + b"\n"))
            continue
        if i == len(lines) and not line.endswith(b"\n") and reason != "blank line":
            reason = f"torn last line (no newline; an episode in flight when the sweep stopped): {reason}"
        bad.append(Rejected(i, reason, line.rstrip(b"\r\n").decode("utf-8", "surrogateescape")))
    return good, bad


def rejection_summary(rejected: list[Rejected], shown: int = 3) -> str:
    """``"3 lines (line 1: blank line; line 4: seed: missing; ...)"``, for one warning line."""
    n = len(rejected)
    listed = "; ".join(f"line {r.line_no}: {r.reason}" for r in rejected[:shown])
    more = f"; and {n - shown} more" if n > shown else ""
    return f"{n} unreadable or invalid line{'s' if n != 1 else ''} ({listed}{more})"


__all__ = ["BACKEND_ERROR", "OPTIONAL", "REQUIRED", "Rejected", "is_valid_row", "parse_line",
           "rejection_summary", "row_problem", "split_lines"]
