"""What a progress scorer or an action prior is shown: the State, and optionally a frame and text.

:func:`describe` turns the true facts of a :class:`~uamcts.domain.state.State` into plain English
with the vocabulary's text forms, for the language models::

    The robot is at the sink. The robot's hand is empty. The mug is in the cabinet.
    The cabinet is closed. ...
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uamcts.domain.state import State
from uamcts.domain.vocabulary import (
    APPLIANCES,
    FACTS,
    OPENABLES,
    STATION_INDEX,
    STATIONS,
    appliance_spec,
    object_spec,
    receptacle_spec,
)


@dataclass(frozen=True, eq=False)
class Observation:
    """One view of the world: the State, and optionally an RGB frame and a scene description.

    ``rgb`` is ``uint8[H, W, 3]``; ``text`` overrides :func:`describe` (for example a description
    written by a perception system). ``frames`` are the robot's camera views
    (:class:`uamcts.sim.cameras.Frames`) for scorers that read them; ``frames_id`` says which
    capture they are (the call cache keys by it: a real capture is never mistaken for a
    rendering of the same facts).
    """

    state: State
    rgb: np.ndarray | None = None
    text: str | None = None
    frames: object | None = None
    frames_id: str | None = None

    def __post_init__(self) -> None:
        if self.rgb is not None:
            rgb = np.asarray(self.rgb)
            if rgb.ndim != 3 or rgb.shape[2] != 3:
                raise ValueError(f"rgb must be HxWx3, got shape {rgb.shape}")
            if rgb.dtype != np.uint8:
                raise ValueError(f"rgb must be uint8, got {rgb.dtype}")
            object.__setattr__(self, "rgb", rgb)

    @property
    def description(self) -> str:
        """The scene description: ``text`` if given, else :func:`describe` of the state."""
        return self.text if self.text is not None else describe(self.state)


def as_observation(x: Observation | State) -> Observation:
    """Accept a bare State where an Observation is expected."""
    if isinstance(x, Observation):
        return x
    if isinstance(x, State):
        return Observation(state=x)
    raise TypeError(f"expected an Observation or a State, got {type(x).__name__}")


def _cap(s: str) -> str:
    return s[:1].upper() + s[1:]


def _join(items: list[str]) -> str:
    if len(items) == 1:
        return items[0]
    return ", ".join(items[:-1]) + " and " + items[-1]


def describe(state: State) -> str:
    """The true facts of ``state`` in plain English, one short sentence each.

    Order: where the robot is, what it holds, where each object is and its properties, which
    doors are open or closed, which appliances are switched on or off.
    """
    true = [FACTS[i] for i in np.flatnonzero(state.facts)]
    by_pred: dict[str, list[tuple[str, ...]]] = {}
    for f in true:
        by_pred.setdefault(f.predicate, []).append(f.args)

    out: list[str] = []
    for (station,) in by_pred.get("at", []):
        out.append(f"The robot is at {STATIONS[STATION_INDEX[station]].text}.")
    held = [object_spec(o).text for (o,) in by_pred.get("holding", [])]
    out.append(f"The robot is holding {_join(held)}." if held else "The robot's hand is empty.")

    for pred, word in (("in", "in"), ("on", "on")):
        for o, r in by_pred.get(pred, []):
            out.append(f"{_cap(object_spec(o).text)} is {word} {receptacle_spec(r).text}.")
    for pred, word in (("clean", "clean"), ("sliced", "sliced"), ("hot", "hot"), ("cold", "cold")):
        for (o,) in by_pred.get(pred, []):
            out.append(f"{_cap(object_spec(o).text)} is {word}.")

    open_ = {r for (r,) in by_pred.get("open", [])}
    for r in OPENABLES:
        out.append(f"{_cap(r.text)} is {'open' if r.name in open_ else 'closed'}.")

    on = {a for (a,) in by_pred.get("is_on", [])}
    on_t = [appliance_spec(a.name).text for a in APPLIANCES if a.name in on]
    off_t = [a.text for a in APPLIANCES if a.name not in on]
    if on_t:
        verb = "is" if len(on_t) == 1 else "are"
        out.append(f"{_cap(_join(on_t))} {verb} switched on.")
    if off_t:
        verb = "is" if len(off_t) == 1 else "are"
        out.append(f"{_cap(_join(off_t))} {verb} switched off.")
    return " ".join(out)


def task_instruction(task: object) -> str:
    """The instruction of a task: any object with ``.instruction``, or a plain string."""
    if isinstance(task, str):
        return task
    text = getattr(task, "instruction", None)
    if not isinstance(text, str):
        raise TypeError(f"a task needs a str .instruction, got {type(task).__name__}")
    return text


def action_text(a: object) -> str:
    """The text form of an action: a vocabulary Action's ``.text``, or a plain string."""
    if isinstance(a, str):
        return a
    text = getattr(a, "text", None)
    if not isinstance(text, str):
        raise TypeError(f"an action needs a str .text, got {type(a).__name__}")
    return text


def observation_key(obs: Observation) -> bytes:
    """What the call cache keys an observation by: the state key and any override text."""
    key = obs.state.key
    if obs.text is not None:
        key += b"\x00" + obs.text.encode()
    if obs.frames_id is not None:
        key += b"\x01" + obs.frames_id.encode()
    return key
