"""The benchmark registry and runner behind ``uamcts bench``.

Speed is measured here, never asserted by timed tests. Each section is a ``measure(quick=False)
-> dict`` function in its own package's ``benchmark`` module; this module only finds, runs and
aggregates them:

>>> from uamcts.benchmarks import run_benchmarks
>>> result = run_benchmarks(["kitchen"], quick=True)      # doctest: +SKIP
>>> result.figures["mj_step_us"], result.meta["sections"]  # doctest: +SKIP

The result is one flat mapping of figures (numbers and a few strings) plus a ``meta`` object:
the machine, the versions, ``MUJOCO_GL``, a timestamp, and per section ``"ran"``,
``"skipped: <why>"`` or ``"error: <what>"``. Dict-valued entries a section returns (its bench
configuration) go under ``meta["config"][section]`` so the figures stay flat.

A section whose module is not there (a package still being written, an optional extra not
installed) is skipped with the reason; an exception inside a section is recorded and the other
sections still run (``BenchResult.ok`` is then False and the CLI exits 1).
"""

from __future__ import annotations

import datetime as _dt
import importlib
import importlib.metadata
import importlib.util
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from uamcts.errors import UnknownNameError


@dataclass(frozen=True)
class Section:
    name: str
    module: str
    description: str
    function: str = "measure"


SECTIONS: dict[str, Section] = {
    s.name: s
    for s in (
        Section("planner", "uamcts.planner.benchmark",
                "tree search throughput: trivial model, MLP ensemble, reference PUCT, extensions"),
        Section("kitchen", "uamcts.sim.benchmark",
                "physics kitchen: cold/warm build, reset, mj_step, render, state read"),
        Section("skills", "uamcts.skills.benchmark",
                "primitives in physics: executor overhead, per-verb wall time, IK, expert episode"),
        Section("world_model", "uamcts.models.world_model.benchmark",
                "ensemble world model: batched and single transitions"),
        Section("agent", "uamcts.agent.benchmark",
                "one decision of the agent with its real models (wm and full), a symbolic episode"),
    )
}


def resolve_sections(names: Iterable[str] | None = None) -> list[str]:
    """Valid section names in registry order; ``None`` or empty means all.

    Accepts items that are themselves comma-separated (``["planner,kitchen"]``); an unknown name
    raises :class:`UnknownNameError` listing the valid ones.
    """
    if names is None:
        return list(SECTIONS)
    wanted: list[str] = []
    for item in names:
        for part in str(item).split(","):
            part = part.strip()
            if not part:
                continue
            if part not in SECTIONS:
                raise UnknownNameError("bench section", part, SECTIONS)
            wanted.append(part)
    if not wanted:
        return list(SECTIONS)
    return [n for n in SECTIONS if n in wanted]


@dataclass
class BenchResult:
    figures: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    section_keys: dict[str, list[str]] = field(default_factory=dict)  # figure names per section

    @property
    def errors(self) -> dict[str, str]:
        return {k: v for k, v in self.meta.get("sections", {}).items() if v.startswith("error")}

    @property
    def ok(self) -> bool:
        return not self.errors

    def to_json(self) -> dict[str, Any]:
        """One flat object: every figure, plus ``"meta"``."""
        return {**self.figures, "meta": self.meta}


def _module_exists(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_meta() -> dict[str, Any]:
    """Machine and software description (no heavy imports: versions come from metadata)."""
    from uamcts import __version__
    from uamcts.provenance import code_label, code_version

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        usable = os.cpu_count()
    return {
        "machine": {"cpu": _cpu_model(), "cores": os.cpu_count(), "usable_cores": usable,
                    "arch": platform.machine(), "os": platform.platform()},
        "python": platform.python_version(),
        "uamcts": __version__,
        "git_commit": code_version()["commit"],
        "code": code_label(),
        "mujoco": _version("mujoco"),
        "torch": _version("torch"),
        "numpy": _version("numpy"),
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        "timestamp": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def _merge(figures: dict[str, Any], config: dict[str, Any], section: str,
           out: dict[str, Any]) -> list[str]:
    added = []
    for key, value in out.items():
        if isinstance(value, dict):  # a section's bench configuration: meta, not a figure
            config.setdefault(section, {})[key] = value
            continue
        if key in figures:  # two sections chose one name: keep both, the later one qualified
            key = f"{section}.{key}"
        figures[key] = value
        added.append(key)
    return added


def run_benchmarks(sections: Iterable[str] | None = None, quick: bool = False,
                   progress: Callable[[str], None] | None = None) -> BenchResult:
    """Run the named sections (default: all) and aggregate their figures.

    ``progress`` gets one line per section as it starts and ends (the CLI prints them on stderr).
    """
    names = resolve_sections(sections)
    result = BenchResult()
    meta = machine_meta()
    meta.update({"quick": bool(quick), "requested": names, "sections": {},
                 "section_wall_s": {}, "config": {}})
    result.meta = meta
    say = progress or (lambda _line: None)
    for name in names:
        sec = SECTIONS[name]
        if not _module_exists(sec.module):
            meta["sections"][name] = f"skipped: module {sec.module} does not exist yet"
            say(f"{name}: {meta['sections'][name]}")
            continue
        say(f"{name}: running ({sec.description})")
        t0 = time.perf_counter()
        try:
            fn = getattr(importlib.import_module(sec.module), sec.function)
            out = fn(quick=quick)
            if not isinstance(out, dict):
                raise TypeError(f"{sec.module}.{sec.function} returned {type(out).__name__}, not dict")
            result.section_keys[name] = _merge(result.figures, meta["config"], name, out)
            meta["sections"][name] = "ran"
        except Exception as err:  # one broken section must not lose the others
            meta["sections"][name] = f"error: {type(err).__name__}: {err}"
            meta.setdefault("tracebacks", {})[name] = traceback.format_exc(limit=8)
        meta["section_wall_s"][name] = round(time.perf_counter() - t0, 3)
        say(f"{name}: {meta['sections'][name]} in {meta['section_wall_s'][name]:.1f} s")
    return result


# ----------------------------------------------------------------------------------------------
# Human-readable table
# ----------------------------------------------------------------------------------------------

def _unit(key: str) -> str:
    for suffix, unit in (("_per_cpu_s", "1/CPU s"), ("_per_s", "1/s"), ("_us", "us"), ("_ms", "ms"),
                         ("_s", "s"), ("_ratio", "x")):
        if key.endswith(suffix) or f"{suffix}_" in key:
            return unit
    return ""


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        if value != value:  # NaN
            return "nan"
        if abs(value) >= 1000:
            return f"{value:,.0f}"
        return f"{value:.4g}"
    return str(value)


def format_table(result: BenchResult) -> str:
    """Figures grouped by section, then one line per skipped or failed section."""
    m = result.meta
    lines = [f"uamcts bench  {m['timestamp']}  {m['machine']['cpu']} ({m['machine']['cores']} cores)"
             f"  python {m['python']}  mujoco {m['mujoco']}  torch {m['torch']}"
             f"  MUJOCO_GL={m['MUJOCO_GL']}{'  [quick]' if m.get('quick') else ''}"]
    keys = list(result.figures)
    width = max([len(k) for k in keys] + [10])
    groups = result.section_keys or {"": keys}
    for sec, sec_keys in groups.items():
        if not sec_keys:
            continue
        if sec:
            lines.append(f"\n[{sec}]  {m['section_wall_s'].get(sec, 0):.1f} s")
        for k in sec_keys:
            lines.append(f"  {k:<{width}}  {_fmt(result.figures[k]):>14}  {_unit(k)}".rstrip())
    others = {k: v for k, v in m["sections"].items() if v != "ran"}
    if others:
        lines.append("")
        for k, v in others.items():
            lines.append(f"[{k}] {v}")
    return "\n".join(lines)


__all__ = ["SECTIONS", "Section", "BenchResult", "resolve_sections", "run_benchmarks",
           "machine_meta", "format_table"]


if __name__ == "__main__":  # python -m uamcts.benchmarks [SECTION ...]
    import json

    r = run_benchmarks(sys.argv[1:] or None, quick=False, progress=lambda s: print(s, file=sys.stderr))
    print(json.dumps(r.to_json(), indent=1))
