"""The packages import one another in one direction only: no cycle between them, counting every
import statement, at module level or inside a function (a deferred import is a dependency too).

Layers, from the bottom: ``uamcts`` (errors, threads, provenance); ``uamcts.planner`` and
``uamcts.domain`` (the symbolic domain), each depending on nothing but the bottom;
``uamcts.sim`` (the simulated kitchen); ``uamcts.skills``; ``uamcts.models``; ``uamcts.agent``;
``uamcts.commands`` and the command line (``uamcts.cli``, ``uamcts.benchmarks``).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: source folder -> the package it installs as (pyproject.toml's package-dir)
FOLDERS = {"uamcts": "uamcts", "domain": "uamcts.domain", "sim": "uamcts.sim", "skills": "uamcts.skills",
           "models": "uamcts.models"}
SUBPACKAGES = ("domain", "sim", "skills", "models", "planner", "agent", "commands")
APP = ("uamcts.cli", "uamcts.benchmarks", "uamcts.__main__")


def _package(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "uamcts":
        return None
    if ".".join(parts[:2]) in APP:
        return "uamcts.app"
    if len(parts) > 1 and parts[1] in SUBPACKAGES:
        return f"uamcts.{parts[1]}"
    return "uamcts"


def _graph() -> tuple[dict[str, set[str]], dict[tuple[str, str], set[str]]]:
    edges: dict[str, set[str]] = defaultdict(set)
    where: dict[tuple[str, str], set[str]] = defaultdict(set)
    for folder, pkg in FOLDERS.items():
        for f in (ROOT / folder).rglob("*.py"):
            rel = f.relative_to(ROOT / folder).with_suffix("")
            module = ".".join([pkg, *rel.parts]).removesuffix(".__init__")
            src = _package(module)
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names = [node.module]
                else:
                    continue
                for name in names:
                    dst = _package(name)
                    if dst and dst != src:
                        edges[src].add(dst)
                        where[(src, dst)].add(str(f.relative_to(ROOT)))
    return edges, where


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(edges):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_the_packages_import_each_other_without_a_cycle():
    edges, where = _graph()
    cycle = _cycle(edges)
    detail = ""
    if cycle:
        detail = "; ".join(f"{a} -> {b} in {sorted(where[(a, b)])[:3]}"
                           for a, b in zip(cycle, cycle[1:]))
    assert cycle is None, detail


def test_the_planner_depends_on_nothing_but_the_bottom_layer():
    edges, where = _graph()
    assert edges.get("uamcts.planner", set()) <= {"uamcts"}, where


def test_the_cycle_finder_finds_one():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}}) is None


def test_the_symbolic_domain_depends_on_nothing_but_the_bottom_layer_and_never_on_physics():
    edges, where = _graph()
    assert edges.get("uamcts.domain", set()) <= {"uamcts"}, where
    physics = {"mujoco", "robosuite", "mink"}
    for f in (ROOT / "domain").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            assert not {n.split(".")[0] for n in names} & physics, f"{f.name} imports {names}"
