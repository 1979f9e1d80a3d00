"""Task suites: tasks given by an instruction and the goal only the referee knows.

A suite is a JSON file::

    {"suite": "unseen", "tasks": [
      {"id": "U01", "instruction": "Put the apple in the fridge and the mug on the table.",
       "goal": ["in(apple,fridge)", "on(mug,dining_table)"], "tidy": true,
       "rewordings": ["...", "..."],
       "scenario": {"start": {"mug": ["sink_basin"]}, "dirty": ["mug"], "open": [], "on": [],
                    "keep_free": []}}]}

``goal`` is written as :func:`uamcts.domain.goals.parse_goal` reads it (``not FACT`` for a false
fact); ``tidy`` adds every door closed and everything off. ``scenario`` is optional: without it
every object the goal names starts away from where the goal wants it
(:func:`uamcts.domain.goals.goal_scenario`). ``rewordings`` are other ways people say the same
thing.

The shipped suite ``unseen`` (``domain/suites/unseen.json``) composes two or three sub-goals
across objects and receptacles; none of its goals is a task of the training family. A suite
task's id is ``<suite>/<id>`` (``unseen/U01``; a user's file: ``path/to/suite.json/U01``), which
:func:`uamcts.domain.tasks.get_task` resolves.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from uamcts.errors import ConfigError, UnknownNameError

SUITES_DIR = Path(__file__).resolve().parent / "suites"
#: shipped suites by name
SHIPPED: dict[str, Path] = {"unseen": SUITES_DIR / "unseen.json"}
_ENTRY_KEYS = {"id", "instruction", "goal", "tidy", "rewordings", "scenario", "notes"}
_SCENARIO_KEYS = {"start", "dirty", "clean", "open", "on", "keep_free", "robot_start"}


@dataclass(frozen=True)
class SuiteTask:
    """One entry: the task (its id prefixed by the suite's) and its rewordings."""

    task: object  # uamcts.domain.tasks.Task
    rewordings: tuple[str, ...] = ()

    @property
    def id(self) -> str:
        return self.task.id


def suite_path(name_or_path: str) -> Path:
    if name_or_path in SHIPPED:
        return SHIPPED[name_or_path]
    p = Path(name_or_path)
    if p.suffix != ".json":
        raise UnknownNameError("suite", name_or_path, tuple(SHIPPED) + ("FILE.json",))
    if not p.is_file():
        raise ConfigError(f"suite file {name_or_path} does not exist")
    return p


def suite_label(name_or_path: str) -> str:
    """How the suite's task ids start: its name when shipped, else the path as given."""
    return name_or_path if name_or_path in SHIPPED else str(name_or_path)


@lru_cache(maxsize=16)
def _load(path: str, label: str) -> tuple[SuiteTask, ...]:
    from uamcts.domain.goals import TIDY_FALSE, goal_task, make_goal, parse_goal
    from uamcts.domain.tasks import Scenario

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise ConfigError(f"suite {path}: not a readable JSON file ({e})") from None
    entries = data.get("tasks") if isinstance(data, dict) else data
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"suite {path}: expected {{\"tasks\": [entries]}} or a list of entries")
    out: list[SuiteTask] = []
    seen: set[str] = set()
    for i, e in enumerate(entries):
        where = f"suite {path}, entry {i}"
        if not isinstance(e, dict):
            raise ConfigError(f"{where}: an entry is an object with id, instruction and goal")
        unknown = sorted(set(e) - _ENTRY_KEYS)
        if unknown:
            raise ConfigError(f"{where}: unknown key {unknown[0]!r}; valid: {', '.join(sorted(_ENTRY_KEYS))}")
        tid, text = e.get("id"), e.get("instruction")
        if not isinstance(tid, str) or not tid.strip() or "/" in tid:
            raise ConfigError(f"{where}: 'id' must be a non-empty name without '/', got {tid!r}")
        if tid in seen:
            raise ConfigError(f"{where}: id {tid!r} appears twice")
        seen.add(tid)
        if not isinstance(text, str) or not text.strip():
            raise ConfigError(f"{where} ({tid}): 'instruction' must be a non-empty text")
        literals = e.get("goal", [])
        if not isinstance(literals, list) or not all(isinstance(x, str) for x in literals):
            raise ConfigError(f"{where} ({tid}): 'goal' must be a list of facts such as "
                              "\"in(mug,cabinet)\" or \"not open(fridge)\"")
        tidy = e.get("tidy", False)
        if not isinstance(tidy, bool):
            raise ConfigError(f"{where} ({tid}): 'tidy' must be true or false")
        if not literals and not tidy:
            raise ConfigError(f"{where} ({tid}): the goal is empty")
        try:
            g = parse_goal(literals) if literals else make_goal((), ())
            goal = make_goal(g.true, tuple(g.false) + (TIDY_FALSE if tidy else ()))
        except ConfigError as err:
            raise ConfigError(f"{where} ({tid}): {err}") from None
        rewordings = e.get("rewordings", [])
        if not isinstance(rewordings, list) or not all(isinstance(r, str) and r.strip()
                                                        for r in rewordings):
            raise ConfigError(f"{where} ({tid}): 'rewordings' must be a list of non-empty texts")
        scenario = None
        if "scenario" in e:
            scenario = _scenario(e["scenario"], f"{where} ({tid})", Scenario)
        task = goal_task(goal, f"{label}/{tid}", text.strip(), scenario)
        out.append(SuiteTask(task, tuple(r.strip() for r in rewordings)))
    return tuple(out)


def _scenario(d, where: str, Scenario):
    from uamcts.domain.vocabulary import APPLIANCES, OBJECTS, OPENABLES, RECEPTACLES, STATIONS

    if not isinstance(d, dict):
        raise ConfigError(f"{where}: 'scenario' must be an object")
    unknown = sorted(set(d) - _SCENARIO_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown scenario key {unknown[0]!r}; valid: "
                          f"{', '.join(sorted(_SCENARIO_KEYS))}")
    objects = [o.name for o in OBJECTS]
    receptacles = [r.name for r in RECEPTACLES]

    def names(key, valid, kind):
        v = d.get(key, [])
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{where}: scenario '{key}' must be a list of names")
        for x in v:
            if x not in valid:
                raise UnknownNameError(kind, x, valid)
        return tuple(v)

    start = d.get("start", {})
    if not isinstance(start, dict):
        raise ConfigError(f"{where}: scenario 'start' maps objects to lists of receptacles")
    pairs = []
    for o, rs in start.items():
        if o not in objects:
            raise UnknownNameError("object", o, objects)
        if isinstance(rs, str):
            rs = [rs]
        if not isinstance(rs, list) or not rs or not all(r in receptacles for r in rs):
            raise ConfigError(f"{where}: scenario start of {o} must be receptacles among "
                              f"{', '.join(receptacles)}")
        pairs.append((o, tuple(rs)))
    return Scenario(start=tuple(pairs), dirty=names("dirty", objects, "object"),
                    clean=names("clean", objects, "object"),
                    robot_start=names("robot_start", [s.name for s in STATIONS], "station"),
                    open=names("open", [r.name for r in OPENABLES], "openable"),
                    on=names("on", [a.name for a in APPLIANCES], "appliance"),
                    keep_free=names("keep_free", receptacles, "receptacle"))


def load_suite(name_or_path: str) -> tuple[SuiteTask, ...]:
    """The suite's tasks (a shipped name such as ``unseen``, or a JSON file)."""
    path = suite_path(name_or_path)
    return _load(str(path.resolve()), suite_label(name_or_path))


def suite_task(task_id: str):
    """``<suite>/<id>`` to its Task; UnknownNameError listing the suite's ids otherwise."""
    label, _, tid = str(task_id).rpartition("/")
    tasks = load_suite(label)
    for st in tasks:
        if st.task.id.rpartition("/")[2] == tid:
            return st.task
    raise UnknownNameError(f"task of suite {label}", tid, [st.task.id.rpartition("/")[2] for st in tasks])


__all__ = ["SHIPPED", "SuiteTask", "load_suite", "suite_label", "suite_path", "suite_task"]
