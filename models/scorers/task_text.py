"""A task-goal encoding read from the instruction TEXT only (never from a task's goal literals).

:func:`parse_instruction` finds, with keyword rules over the vocabulary's text forms and a few
common synonyms, what the instruction asks for:

* ``template``: ``clean_place`` (clean, wash, rinse, scrub), ``slice_place`` (a slice of, slice,
  cut), ``heat_place`` (hot, heat, warm, cook), ``cool_place`` (cold, cool, chill), else ``place``;
* ``obj``: the first object named (``"a slice of bread"`` names the bread loaf);
* ``target``: the last receptacle named outside the tidying clauses (clauses, split at
  punctuation, that speak of doors, switches or tidying up) that is not a source ("from the drawer", "out of the fridge"); longest phrases first, so "the
  counter beside the sink" is not read as "the sink".

It reads nothing else: the learned scorer and prior see the State and this parse, the same
information a robot that hears the instruction has. Names that are not found stay ``None`` (their
one-hot encodings are zero).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from uamcts.domain.vocabulary import OBJECT_INDEX, OBJECTS, RECEPTACLE_INDEX, RECEPTACLES

TEMPLATES = ("place", "clean_place", "slice_place", "heat_place", "cool_place")

_TEMPLATE_WORDS = (
    ("slice_place", r"\b(a slice of|slice of|slices? of|slice|sliced|cut)\b"),
    ("clean_place", r"\b(clean|cleaned|wash|washed|rinse|rinsed|scrub|scrubbed)\b"),
    ("heat_place", r"\b(hot|heat|heated|warm|warmed|cook|cooked)\b"),
    ("cool_place", r"\b(cold|cool|cooled|chill|chilled)\b"),
)

#: extra phrases per object (the vocabulary's text without "the" is always one)
_OBJECT_SYNONYMS: dict[str, tuple[str, ...]] = {
    "bread": ("bread loaf", "loaf of bread", "loaf", "bread"),
    "bread_slice": ("bread slice", "slice of bread", "toast"),
    "tomato_slice": ("tomato slice", "slice of tomato"),
    "mug": ("mug", "coffee mug"),
    "pan": ("pan", "frying pan", "skillet"),
}

#: extra phrases per receptacle
_RECEPTACLE_SYNONYMS: dict[str, tuple[str, ...]] = {
    "fridge": ("fridge", "refrigerator"),
    "drawer": ("drawer",),
    "sink_basin": ("sink basin", "sink"),
    "microwave": ("microwave", "microwave oven"),
    "cabinet": ("cabinet", "cupboard"),
    "trash_can": ("trash can", "trash", "bin", "garbage", "rubbish bin", "waste bin"),
    "counter_fridge": ("counter beside the fridge", "counter next to the fridge", "counter by the fridge"),
    "counter_drawer": ("counter above the drawer", "counter over the drawer", "counter by the drawer"),
    "counter_sink": ("counter beside the sink", "counter next to the sink", "counter by the sink"),
    "burner_left": ("left burner", "left stove burner", "left hob"),
    "burner_right": ("right burner", "right stove burner", "right hob"),
    "counter_microwave": ("counter beside the microwave", "counter next to the microwave",
                          "counter by the microwave"),
    "counter_cabinet": ("counter beside the cabinet", "counter next to the cabinet", "counter by the cabinet"),
    "dining_table": ("dining table", "table"),
}

_SOURCE_RE = re.compile(r"\b(from|out of|off)\s+(the\s+)?$")
_CLAUSE_RE = re.compile(r"[,;:.]")
#: clauses about tidying up (doors, switches) name no target
_TIDY_RE = re.compile(r"\b(doors?|closed|switch(ed)?|tidy|kitchen)\b")


@dataclass(frozen=True)
class TaskSpec:
    """What an instruction asks for, as far as the text says."""

    template: str
    obj: str | None
    target: str | None

    @property
    def placed(self) -> str | None:
        """The object that must end at the target: the slice for ``slice_place``."""
        if self.obj is None:
            return None
        if self.template == "slice_place":
            for o in OBJECTS:
                if o.slice_of == self.obj:
                    return o.name
        return self.obj


def _phrases(names_texts: dict[str, tuple[str, ...]]) -> list[tuple[str, re.Pattern]]:
    out = []
    for name, phrases in names_texts.items():
        for p in phrases:
            out.append((name, re.compile(r"\b" + re.escape(p) + r"s?\b")))
    # longest phrase first
    out.sort(key=lambda x: -len(x[1].pattern))
    return out


def _object_table() -> dict[str, tuple[str, ...]]:
    table = {}
    for o in OBJECTS:
        base = o.text.removeprefix("the ")
        table[o.name] = tuple(dict.fromkeys(_OBJECT_SYNONYMS.get(o.name, ()) + (base,)))
    return table


def _receptacle_table() -> dict[str, tuple[str, ...]]:
    table = {}
    for r in RECEPTACLES:
        base = r.text.removeprefix("the ")
        table[r.name] = tuple(dict.fromkeys(_RECEPTACLE_SYNONYMS.get(r.name, ()) + (base,)))
    return table


_OBJ_PATTERNS = _phrases(_object_table())
_REC_PATTERNS = _phrases(_receptacle_table())


def _mentions(text: str, patterns) -> list[tuple[int, int, str]]:
    """Non-overlapping mentions (start, end, name), longest phrases win."""
    taken = np.zeros(len(text) + 1, dtype=bool)
    found = []
    for name, pat in patterns:
        for m in pat.finditer(text):
            if taken[m.start():m.end()].any():
                continue
            taken[m.start():m.end()] = True
            found.append((m.start(), m.end(), name))
    found.sort()
    return found


@lru_cache(maxsize=4096)
def parse_instruction(instruction: str) -> TaskSpec:
    """The :class:`TaskSpec` of an instruction (see the module docstring)."""
    text = " ".join(str(instruction).lower().split())
    main = " , ".join(c for c in _CLAUSE_RE.split(text) if c.strip() and not _TIDY_RE.search(c))
    template = "place"
    for name, pat in _TEMPLATE_WORDS:
        if re.search(pat, main):
            template = name
            break
    objs = _mentions(main, _OBJ_PATTERNS)
    obj = None
    for _s, _e, name in objs:
        spec = OBJECTS[OBJECT_INDEX[name]]
        if spec.slice_of is not None:
            # "a slice of bread" / "the bread slice": the task names the loaf
            obj, template = spec.slice_of, "slice_place"
        else:
            obj = name
        break
    target = None
    for s, _e, name in _mentions(main, _REC_PATTERNS):
        if _SOURCE_RE.search(main[:s]):
            continue
        target = name
    return TaskSpec(template, obj, target)


def spec_encoding(spec: TaskSpec) -> np.ndarray:
    """float32[5 + objects + receptacles]: template, object and target one-hots."""
    out = np.zeros(len(TEMPLATES) + len(OBJECTS) + len(RECEPTACLES), dtype=np.float32)
    out[TEMPLATES.index(spec.template)] = 1.0
    if spec.obj is not None:
        out[len(TEMPLATES) + OBJECT_INDEX[spec.obj]] = 1.0
    if spec.target is not None:
        out[len(TEMPLATES) + len(OBJECTS) + RECEPTACLE_INDEX[spec.target]] = 1.0
    return out


def goal_specs(goal) -> list[TaskSpec]:
    """The :class:`TaskSpec` of each object goal of ``goal`` (a grounded
    :class:`uamcts.domain.astar.Goal`), in the goal's order: what a model trained on the
    single-object family reads, one object goal at a time. A goal that names no object (only
    doors and switches) has one spec that names nothing."""
    from uamcts.domain.goals import object_goal_spec, object_goals

    specs = [TaskSpec(*object_goal_spec(og)) for og in object_goals(goal)]
    return specs or [TaskSpec("place", None, None)]


def active_spec(goal, facts: np.ndarray) -> tuple[TaskSpec, int, int]:
    """(spec, k, n): the first object goal whose literals do not all hold in ``facts`` (the last
    one when all hold: what is left is the tidying), how many come before it, and how many
    there are."""
    from uamcts.domain.goals import object_goals
    from uamcts.domain.vocabulary import FACT_INDEX

    facts = np.asarray(facts, dtype=bool)
    ogs = object_goals(goal)
    specs = goal_specs(goal)
    for k, og in enumerate(ogs):
        if not all(facts[FACT_INDEX[lit]] for lit in og.literals):
            return specs[k], k, len(specs)
    return specs[-1], len(specs) - 1, len(specs)


def understood_goal(task: object):
    """The goal a model should read for ``task``: the agent's grounded goal where the task view
    carries one (``understood_goal``), else the ``rules`` grounder's reading of its instruction
    (a plain string or any object with ``.instruction``); None when nothing is understood.
    Never a task's own goal literals."""
    goal = getattr(task, "understood_goal", None)
    if goal is not None:
        return goal
    from uamcts.models.observation import task_instruction

    return _rules_goal(task_instruction(task))


@lru_cache(maxsize=1024)
def _rules_goal(instruction: str):
    from uamcts.models.grounders.rules import RulesGrounder

    return RulesGrounder(cache_size=0).ground(instruction).goal


def goal_label(goal) -> str:
    """A short, order-free text of a goal for cache keys."""
    if goal is None:
        return "-"
    return ";".join(goal.true) + "|" + ";".join(sorted(goal.false))


__all__ = ["TEMPLATES", "TaskSpec", "active_spec", "goal_label", "goal_specs",
           "parse_instruction", "spec_encoding", "understood_goal"]
