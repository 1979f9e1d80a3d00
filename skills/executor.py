"""Execute one discrete action in physics and report an Outcome; never raise.

Order of business for every action:

1. **Preconditions** are checked on the facts *read from physics* with the symbolic rules (hand
   not empty, container closed, not at the station, ...). A failure is a ``precondition``
   violation and nothing moves.
2. **The motion** runs (``uamcts.skills.primitives``) under the monitors: robot-fixture contact
   outside the target is a ``collision``, a lost grasp a ``drop``, an IK residual above
   tolerance (or an IK step that no joint-limit-respecting solution exists for) ``unreachable``,
   a motion that does not converge ``timeout``, NaN or MuJoCo's
   bad-acceleration warning ``sim_unstable`` (the world is then restored to where it was before
   the action, so it stays physically consistent).
3. **The effect** is checked: the facts the symbolic rules say the action changes must have
   changed in physics. A motion that completed without its effect (a door that swung back, a
   knob that slipped) is a ``timeout``: it did not achieve its effect within its budget.

The Outcome counts the physics steps and the wall time of the whole action.
"""

from __future__ import annotations

import time

import mink
import numpy as np

from uamcts.errors import ConfigError
from uamcts.domain.rules import apply as symbolic_apply
from uamcts.domain.rules import precondition_failure
from uamcts.domain.outcome import Outcome, Violation
from uamcts.sim.predicates import current_station, held_object, read_facts
from uamcts.domain.vocabulary import ACTIONS, FACTS, NUM_ACTIONS, Action, Verb
from uamcts.skills import grasp as g
from uamcts.skills import primitives as P
from uamcts.skills.config import SkillConfig
from uamcts.skills.ik import IKInfeasible
from uamcts.skills.motion import Motion, MotionFailure

PRIMITIVES = {
    Verb.NAVIGATE: P.navigate,
    Verb.PICKUP: P.pickup,
    Verb.PUT: P.put,
    Verb.OPEN: P.open_fixture,
    Verb.CLOSE: P.close_fixture,
    Verb.TOGGLE_ON: P.toggle_on,
    Verb.TOGGLE_OFF: P.toggle_off,
    Verb.SLICE: P.slice_object,
}


def resolve_action(action: Action | int | str) -> Action:
    if isinstance(action, Action):
        return action
    if isinstance(action, (int, np.integer)):
        if not 0 <= int(action) < NUM_ACTIONS:
            raise ConfigError(f"action index {int(action)} out of range; valid: 0..{NUM_ACTIONS - 1}")
        return ACTIONS[int(action)]
    from uamcts.domain.vocabulary import action as by_name

    return by_name(str(action))


class Executor:
    """Runs actions on one Kitchen. Keep one per Kitchen (it holds the IK model)."""

    def __init__(self, kitchen, config: SkillConfig | None = None):
        self.kitchen = kitchen
        self.config = config or SkillConfig()
        self.motion = Motion(kitchen, self.config)
        g.configure(kitchen, self.config.grasp_mode)
        self.last_predicted: np.ndarray | None = None  # the symbolic prediction of the last action

    def execute(self, action: Action | int | str) -> Outcome:
        a = resolve_action(action)
        k, mo = self.kitchen, self.motion
        t0 = time.perf_counter()
        mo.steps = 0
        facts = read_facts(k)
        predicted, _, _ = symbolic_apply(facts, a)
        self.last_predicted = predicted
        why = precondition_failure(facts, a)
        if why:
            return Outcome(False, Violation.PRECONDITION, why, 0, time.perf_counter() - t0)
        snap = k.snapshot()
        station = current_station(k)
        held = held_object(k)
        if k.grasped is not None and held != k.grasped:  # a friction grasp lost it in between
            k.grasped = None
        if k.grasped is None:
            mo.held_turn = 0.0  # nothing held: no wrist turn of it to undo
        mo.sync_check_model()
        mo.carrying = held
        mo.allowed_geoms = set()
        mo.target_geoms = _target_geoms(k, a)
        try:
            fail = PRIMITIVES[a.verb](mo, a.target)
        except IKInfeasible as err:  # a target beyond the limits: the world itself is sound
            fail = MotionFailure(Violation.UNREACHABLE, f"no IK step within the joint limits ({err})")
        except (FloatingPointError, np.linalg.LinAlgError, mink.MinkError) as err:
            fail = MotionFailure(Violation.SIM_UNSTABLE, f"numerical failure: {err}")
        mo.allowed_geoms = set()
        if fail is not None and fail.violation is Violation.SIM_UNSTABLE:
            k.restore(snap)
        if fail is not None:
            self._recover(station)
        steps = mo.steps
        wall = time.perf_counter() - t0
        if fail is not None:
            return Outcome(False, fail.violation, fail.detail, steps, wall)
        after = read_facts(k)
        changed = np.flatnonzero(predicted != facts)
        missing = [FACTS[i].key for i in changed if after[i] != predicted[i]]
        if missing:
            return Outcome(False, Violation.TIMEOUT, "effect not achieved: " + ", ".join(missing), steps, wall)
        return Outcome(True, None, "", steps, wall)

    def _recover(self, station: str | None) -> None:
        """After a failure: let go of any fixture part, keep a held object, stand still; then,
        if the primitive started at ``station`` and moved the base off it (a door is worked from
        further back), the arm goes home and the base drives back. Without this the robot stood
        where the failure left it, at no station, and a retry was refused for that."""
        k = self.kitchen
        # a friction grasp can lose its object: the hand then holds nothing (a weld never lets go)
        held = k.grasped if k.grasped is not None and held_object(k) == k.grasped else None
        k.grasped = held
        for name, eq in k.km.grasp_welds.items():
            if name != held:
                k.data.eq_active[eq] = 0
        if held is None and k.servo.gripper_closed:
            k.servo.gripper_closed = False
        if held is None and k.servo.squeeze is not None:
            k.servo.set_squeeze(None)
        k.servo.hold_current()
        self.motion.carrying = held
        self.motion._step(50)
        if station is None or current_station(k) == station:
            return
        if self.motion.home() is None:
            self.motion.move_base([k.layout.station(station)])


def _target_geoms(kitchen, a: Action) -> set[int]:
    """Collision geoms of the fixture the action works on (its station's module for open, close,
    put, pickup and toggle; none for navigate)."""
    from uamcts.domain.vocabulary import APPLIANCES, RECEPTACLES

    if a.verb is Verb.NAVIGATE:
        return set()
    if a.verb in (Verb.TOGGLE_ON, Verb.TOGGLE_OFF):
        station = next(x.station for x in APPLIANCES if x.name == a.target)
    elif a.verb in (Verb.OPEN, Verb.CLOSE, Verb.PUT):
        station = next(r.station for r in RECEPTACLES if r.name == a.target)
    else:
        from uamcts.sim.predicates import object_location

        where = object_location(kitchen, a.target)
        if where is None:
            return set()
        station = next(r.station for r in RECEPTACLES if r.name == where)
    m = kitchen.model
    bodies = {b for b, _, _ in kitchen.km.fixture_bodies[station]}
    return {g for g in kitchen.km.fixture_geoms.tolist() if m.geom_bodyid[g] in bodies}


def execute(kitchen, action, config: SkillConfig | None = None) -> Outcome:
    """One-shot convenience: build an Executor for ``kitchen`` (cached on it) and run ``action``."""
    ex = getattr(kitchen, "_executor", None)
    if ex is None or (config is not None and ex.config != config):
        ex = Executor(kitchen, config)
        kitchen._executor = ex
    return ex.execute(action)


__all__ = ["Executor", "PRIMITIVES", "execute", "resolve_action", "g"]
