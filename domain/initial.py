"""The symbolic initial-condition sampler: where everything starts, for a task and a layout.

:func:`sample_initial` draws an :class:`InitialConditions` that the physics kitchen realises (it
places each object geometrically inside the chosen receptacle's region, opens the listed doors,
switches the listed appliances on) and whose :meth:`InitialConditions.facts` is the symbolic
State's fact vector.

Rules:

* the task's scenario fixes the constrained objects (one receptacle drawn uniformly among the
  allowed ones that have room), their cleanliness, the doors that start open, the appliances that
  start on and the stations the robot may start at;
* every other object that exists at the start (all but the slices, which never exist at the
  start) is a distractor, placed uniformly among its sensible receptacles (:data:`START_PLACES`,
  closed containers included) that are not in the scenario's ``keep_free`` and still have room
  (:data:`uamcts.domain.rules.CAPACITY`);
* cleanable objects the scenario does not fix are clean or dirty with probability 1/2;
* the start is consistent with the rules of :mod:`uamcts.domain.rules`: coolable objects in the
  fridge are cold (it has been closed a while), heatable objects in a running microwave or on a
  running burner are hot, cleanable objects in the basin under a running faucet are clean; a
  running microwave has its door closed.

Draws happen in a fixed order, so the result is a function of the task, the layout and the rng
state. The layout is validated but constrains nothing yet: layouts move fixtures around, the
vocabulary and the station-receptacle map are the same in all of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uamcts.errors import SceneError, UnknownNameError
from uamcts.domain.rules import CAPACITY
from uamcts.domain.layout_names import LAYOUT_NAMES
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.tasks import COUNTERS, Task
from uamcts.domain.vocabulary import (
    APPLIANCES,
    FACT_INDEX,
    NUM_FACTS,
    OBJECTS,
    OPENABLES,
    STATIONS,
    object_spec,
    receptacle_spec,
)

def layout_names() -> tuple[str, ...]:
    """The physics kitchen's layouts (read from ``uamcts.domain.layout_names``, which builds
    nothing: the layouts module itself imports robosuite)."""
    return LAYOUT_NAMES


def check_layout(layout: str) -> str:
    names = layout_names()
    if layout not in names:
        raise UnknownNameError("layout", layout, names)
    return layout


#: where each object may start when a scenario does not constrain it (sensible places only: no
#: pan in the microwave, no knife in the trash; nothing starts in the trash can)
START_PLACES: dict[str, tuple[str, ...]] = {
    "mug": ("cabinet", "microwave", "sink_basin", "dining_table") + COUNTERS,
    "bread": ("fridge", "cabinet", "dining_table") + COUNTERS,
    "knife": ("drawer", "sink_basin", "dining_table") + COUNTERS,
    "apple": ("fridge", "dining_table") + COUNTERS,
    "pan": ("cabinet", "burner_left", "burner_right", "sink_basin") + COUNTERS,
    "bowl": ("cabinet", "fridge", "microwave", "sink_basin", "dining_table") + COUNTERS,
    "cup": ("cabinet", "fridge", "microwave", "sink_basin", "dining_table") + COUNTERS,
    "tomato": ("fridge", "dining_table") + COUNTERS,
    "sponge": ("drawer", "cabinet", "sink_basin", "counter_sink"),
}
assert set(START_PLACES) == {o.name for o in OBJECTS if o.slice_of is None}


@dataclass(frozen=True)
class InitialConditions:
    """A symbolic start: robot station, object placements, cleanliness, doors, appliances."""

    task_id: str
    layout: str
    robot_station: str
    placements: tuple[tuple[str, str], ...]  # (object, receptacle), every object that exists
    clean: tuple[str, ...]  # cleanable objects that start clean (the other cleanables are dirty)
    open: tuple[str, ...] = ()  # openables that start open (the others are closed)
    on: tuple[str, ...] = ()  # appliances that start on
    hot: tuple[str, ...] = ()
    cold: tuple[str, ...] = ()

    @property
    def placement(self) -> dict[str, str]:
        return dict(self.placements)

    def receptacle_of(self, obj: str) -> str | None:
        return self.placement.get(obj)

    def contents(self, receptacle: str) -> tuple[str, ...]:
        return tuple(o for o, r in self.placements if r == receptacle)

    @property
    def dirty(self) -> tuple[str, ...]:
        return tuple(
            o for o, _ in self.placements if object_spec(o).cleanable and o not in self.clean
        )

    def fact_keys(self) -> list[str]:
        from uamcts.domain.tasks import loc_fact

        keys = [f"at({self.robot_station})"]
        keys += [loc_fact(o, r) for o, r in self.placements]
        keys += [f"open({r})" for r in self.open]
        keys += [f"is_on({a})" for a in self.on]
        keys += [f"clean({o})" for o in self.clean]
        keys += [f"hot({o})" for o in self.hot]
        keys += [f"cold({o})" for o in self.cold]
        return keys

    def facts(self) -> np.ndarray:
        """The fact vector (order: ``uamcts.domain.vocabulary.FACTS``)."""
        facts = np.zeros(NUM_FACTS, dtype=bool)
        for k in self.fact_keys():
            facts[FACT_INDEX[k]] = True
        return facts

    def state(self, features: np.ndarray | None = None) -> State:
        """A symbolic State (features zero unless given: poses come from physics)."""
        if features is None:
            features = np.zeros(NUM_FEATURES, dtype=np.float32)
        return State(self.facts(), features)

    def to_dict(self) -> dict:
        return {
            "task_id": self.task_id,
            "layout": self.layout,
            "robot_station": self.robot_station,
            "placements": dict(self.placements),
            "clean": list(self.clean),
            "open": list(self.open),
            "on": list(self.on),
            "hot": list(self.hot),
            "cold": list(self.cold),
        }


def _choose(rng: np.random.Generator, options: list[str]) -> str:
    return options[int(rng.integers(len(options)))]


#: draws of a goal-built task before its start is given up as always meeting the goal
GOAL_UNMET_DRAWS = 32


def sample_initial(task: Task, layout: str, rng: np.random.Generator) -> InitialConditions:
    """Draw the initial conditions of ``task`` in ``layout`` (see the module docstring).

    A task made from a goal (:func:`uamcts.domain.goals.goal_task`) never starts with its goal
    met: such a draw is redrawn from the same generator (deterministic), up to
    :data:`GOAL_UNMET_DRAWS` times. The task family and T1-T5 cannot start met (their scenarios
    keep the object away from its target), so their draws are untouched.
    """
    from uamcts.domain.goals import GOAL_TEMPLATE

    check_layout(layout)
    if task.template != GOAL_TEMPLATE:
        return _sample_once(task, layout, rng)
    for _ in range(GOAL_UNMET_DRAWS):
        ic = _sample_once(task, layout, rng)
        if not task.is_success(ic.facts()):
            return ic
    raise SceneError(f"task {task.id}: its goal already holds in every start drawn "
                     f"({GOAL_UNMET_DRAWS} draws): give it a scenario that leaves something to do")


def _sample_once(task: Task, layout: str, rng: np.random.Generator) -> InitialConditions:
    sc = task.scenario
    count = {r: 0 for r in CAPACITY}
    place: dict[str, str] = {}

    for obj, allowed in sc.start:
        if object_spec(obj).slice_of is not None:
            raise SceneError(f"task {task.id}: a slice ({obj}) cannot exist at the start")
        room = [r for r in allowed if count[r] < CAPACITY[r]]
        if not room:
            raise SceneError(f"task {task.id}: no room for the {obj} in {', '.join(allowed)}")
        r = _choose(rng, room)
        place[obj] = r
        count[r] += 1

    keep_free = set(sc.keep_free)
    for spec in OBJECTS:
        o = spec.name
        if spec.slice_of is not None or o in place:
            continue
        options = [r for r in START_PLACES[o] if r not in keep_free and count[r] < CAPACITY[r]]
        if not options:
            options = [r for r in START_PLACES[o] if count[r] < CAPACITY[r]]
        if not options:
            raise SceneError(f"task {task.id}: no room left for the {o}")
        r = _choose(rng, options)
        place[o] = r
        count[r] += 1

    placements = tuple((o.name, place[o.name]) for o in OBJECTS if o.name in place)

    clean: list[str] = []
    for o, _ in placements:
        if not object_spec(o).cleanable:
            continue
        if o in sc.dirty:
            continue
        if o in sc.clean or rng.random() < 0.5:
            clean.append(o)

    openables = {r.name for r in OPENABLES}
    appliances = {a.name for a in APPLIANCES}
    for r in sc.open:
        if r not in openables:
            raise UnknownNameError("openable", r, sorted(openables))
    for a in sc.on:
        if a not in appliances:
            raise UnknownNameError("appliance", a, sorted(appliances))
    if "microwave" in sc.on and "microwave" in sc.open:
        raise SceneError(f"task {task.id}: a running microwave must start with its door closed")

    stations = list(sc.robot_start) or [s.name for s in STATIONS]
    robot = _choose(rng, stations)

    # consistency with the domain's rules
    on = set(sc.on)
    hot, cold = [], []
    for o, r in placements:
        spec = object_spec(o)
        if spec.coolable and r == "fridge":
            cold.append(o)
        app = receptacle_spec(r).appliance
        if spec.heatable and app in on and app != "faucet":
            hot.append(o)
            if o in cold:
                cold.remove(o)
        if spec.cleanable and app == "faucet" and "faucet" in on and o not in clean:
            clean.append(o)
    order = {o.name: i for i, o in enumerate(OBJECTS)}
    return InitialConditions(
        task_id=task.id,
        layout=layout,
        robot_station=robot,
        placements=placements,
        clean=tuple(sorted(clean, key=order.__getitem__)),
        open=tuple(r.name for r in OPENABLES if r.name in sc.open),
        on=tuple(a.name for a in APPLIANCES if a.name in on),
        hot=tuple(sorted(hot, key=order.__getitem__)),
        cold=tuple(sorted(cold, key=order.__getitem__)),
    )


def initial_facts(task: Task, layout: str = "galley", seed: int = 0) -> np.ndarray:
    """The fact vector of ``sample_initial(task, layout, np.random.default_rng(seed))``."""
    return sample_initial(task, layout, np.random.default_rng(seed)).facts()


__all__ = [
    "InitialConditions",
    "START_PLACES",
    "check_layout",
    "initial_facts",
    "layout_names",
    "sample_initial",
]
