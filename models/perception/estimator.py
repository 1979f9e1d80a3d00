"""The state estimator: what the robot believes, from its cameras, its odometry and its memory.

The agent plans from this belief, never from the simulator's bookkeeping. Each fact has a
belief (true or false) and a confidence in 0..1:

1. **Survey.** Before the first action the head camera looks at the kitchen from every
   station's pose (a mapping pass, as a robot does before it works in a room). What it shows is
   believed; what is hidden (inside a closed door) is not yet known.
2. **Prediction.** After a primitive the robot's skill reports success or failure. A success
   applies the domain's rules to the belief (the robot knows what its own actions do: a mug put
   in a running microwave becomes hot); a failure changes nothing until the cameras say what
   happened.
3. **Correction.** The head and wrist cameras are read by the perception network. A fact the
   frames show, with a clear answer (P > 0.8 or < 0.2), replaces the belief. An object seen
   has exactly one place (its most probable one); a receptacle in view and open whose object
   is not seen no longer holds it.
4. **Standing conditions.** The object-state rules hold for the belief too: what is believed in
   the closed fridge is cold, in the running microwave or on a lit burner hot, under the running
   tap clean.
5. **Unknown places.** An object whose place is not known is believed to be where objects of
   its kind were most often found when the training episodes began (the location prior kept in
   the checkpoint), among the receptacles not yet searched. That is a belief the cameras then
   confirm or correct, so the agent opens the cabinet to find the mug, and looks elsewhere if it
   is not there.

``at(station)`` comes from odometry against the kitchen's map; hot, cold and clean of objects
that look the same either way come from the rules (memory), starting from the prior of the
training episodes' first states. Features: odometry and the gripper from proprioception, object
positions and joint openings from the network where in view, else kept.
"""

from __future__ import annotations

import math

import numpy as np

from uamcts.models.perception.labels import VISUAL
from uamcts.models.perception.network import FEATURE_TARGET_INDEX
from uamcts.domain.state import FEATURE_INDEX, NUM_FEATURES, State
from uamcts.domain.vocabulary import (FACT_INDEX, FACTS, NUM_FACTS, OBJECTS, RECEPTACLES,
                                      STATIONS)

#: a fact the frames show replaces the belief when its probability is this far from 0.5
DECISIVE = 0.3
#: the confidence a remembered fact keeps per step it is not seen again
MEMORY_DECAY = 0.98
#: the gripper opening (0 closed .. 1 open) with something between the fingers: a mug holds
#: them at 0.76, the knife's handle at 0.30; open they read 0.99, closed on nothing 0
HELD_OPENING = (0.1, 0.95)
_OBJECT_QUAT = (1.0, 0.0, 0.0, 0.0)


def _location_facts() -> dict[str, np.ndarray]:
    out = {}
    for o in OBJECTS:
        idx = [i for i, f in enumerate(FACTS) if f.predicate in ("in", "on") and f.args[0] == o.name]
        out[o.name] = np.array(idx)
    return out


LOCATION_FACTS = _location_facts()
HOLDING_FACT = {o.name: FACT_INDEX[f"holding({o.name})"] for o in OBJECTS}
AT_FACT = {s.name: FACT_INDEX[f"at({s.name})"] for s in STATIONS}
_RECEPTACLE_OF_FACT = {i: f.args[1] for i, f in enumerate(FACTS) if f.predicate in ("in", "on")}


class StateEstimator:
    """The belief of one episode. ``cameras``: :class:`uamcts.sim.cameras.RobotCameras` on the
    world's kitchen; ``model``: :class:`uamcts.models.perception.model.PerceptionModel`."""

    def __init__(self, model, cameras, kitchen):
        self.model = model
        self.cameras = cameras
        self.kitchen = kitchen
        priors = model.header.get("priors", {})
        self.location_prior: dict[str, dict[str, float]] = priors.get("location", {})
        self.memory_prior: dict[str, float] = priors.get("memory", {})
        self.facts = np.zeros(NUM_FACTS, dtype=bool)
        self.confidence = np.zeros(NUM_FACTS, dtype=np.float32)
        self.features = np.zeros(NUM_FEATURES, dtype=np.float32)
        self.ruled_out: dict[str, set[str]] = {o.name: set() for o in OBJECTS}
        self.perceive_seconds: list[float] = []
        self.last_frames = None  # the last capture at the robot's own pose

    # -- the lifecycle ------------------------------------------------------------------------
    def reset(self) -> State:
        """A fresh belief: priors for what no camera shows, then the survey."""
        self.facts[:] = False
        self.confidence[:] = 0.0
        self.features[:] = 0.0
        for o in OBJECTS:
            self.features[FEATURE_INDEX[f"{o.name}.qw"]: FEATURE_INDEX[f"{o.name}.qw"] + 4] = _OBJECT_QUAT
        for key, p in self.memory_prior.items():
            i = FACT_INDEX[key]
            self.facts[i] = p > 0.5
            self.confidence[i] = abs(2 * p - 1)
        for k in self.ruled_out:
            self.ruled_out[k].clear()
        self._odometry()
        for s in STATIONS:
            pose = self.kitchen.layout.station(s.name)
            self._observe(s.name, survey_pose=pose)
        self._odometry()
        self._hypothesise()
        self._settle()
        return self.state()

    def update(self, action: int, success: bool) -> State:
        """The belief after ``action`` ran and its skill reported ``success``."""
        from uamcts.domain import rules as domain

        self.confidence *= MEMORY_DECAY
        if success:
            nxt, violation, _ = domain.apply(self.facts, int(action))
            if violation is None:
                changed = nxt != self.facts
                self.facts = nxt
                self.confidence[changed] = np.maximum(self.confidence[changed], 0.9)
        self._odometry()
        self._grip()
        from uamcts.sim.predicates import current_station

        self._observe(current_station(self.kitchen))
        self._hypothesise()
        self._settle()
        return self.state()

    def state(self) -> State:
        return State(self.facts.copy(), self.features.copy())

    def uncertainty(self, fact_indices) -> float:
        """1 - the mean confidence over ``fact_indices`` (0 when none is named)."""
        idx = list(fact_indices)
        return float(1.0 - self.confidence[idx].mean()) if idx else 0.0

    # -- the parts ----------------------------------------------------------------------------
    def _odometry(self) -> None:
        from uamcts.sim.predicates import current_station

        base = self.kitchen.base_pose()
        here = current_station(self.kitchen)
        for s, i in AT_FACT.items():
            self.facts[i] = s == here
            self.confidence[i] = 1.0
        f = self.features
        f[FEATURE_INDEX["base.x"]], f[FEATURE_INDEX["base.y"]] = base.x, base.y
        f[FEATURE_INDEX["base.sin_yaw"]] = math.sin(base.yaw)
        f[FEATURE_INDEX["base.cos_yaw"]] = math.cos(base.yaw)
        from uamcts.sim.predicates import gripper_opening

        f[FEATURE_INDEX["gripper.opening"]] = gripper_opening(self.kitchen)

    def _something_between_fingers(self) -> bool:
        """The fingers are neither open nor closed on nothing (proprioception: their encoders)."""
        return HELD_OPENING[0] <= self.features[FEATURE_INDEX["gripper.opening"]] < HELD_OPENING[1]

    def _grip(self) -> None:
        """What the hand holds, from the gripper: a held object stays held while something is
        between the fingers; fingers open, or closed on nothing, hold nothing."""
        if self._something_between_fingers():
            return
        for o in OBJECTS:
            h = HOLDING_FACT[o.name]
            if self.facts[h]:
                self._set(h, False, 1.0)  # where it went is for the cameras to say

    def _proprio(self, survey_pose) -> np.ndarray:
        v = np.array([self.features[FEATURE_INDEX[n]] for n in
                      ("base.x", "base.y", "base.sin_yaw", "base.cos_yaw", "gripper.opening")] + [0.0],
                     dtype=np.float32)
        if survey_pose is not None:
            v[:4] = (survey_pose.x, survey_pose.y, math.sin(survey_pose.yaw), math.cos(survey_pose.yaw))
            v[5] = 1.0
        return v

    def _observe(self, station: str | None, survey_pose=None) -> None:
        import time

        t0 = time.perf_counter()
        views = ("head",) if survey_pose is not None else ("head", "wrist")
        frames = self.cameras.capture(views, head_pose=survey_pose)
        if survey_pose is None:
            self.last_frames = frames
        p = self.model.perceive(frames, self._proprio(survey_pose))
        if survey_pose is None:
            self.perceive_seconds.append(time.perf_counter() - t0)
        self._fuse(p, station, survey=survey_pose is not None)

    def _fuse(self, p, station: str | None, survey: bool) -> None:
        shown = (p.p_shown > 0.5) & VISUAL
        decisive = np.abs(p.p_fact - 0.5) > DECISIVE
        conf = np.abs(2 * p.p_fact - 1)
        # doors, appliances, the cut loaf, the mug's dirt: first, since an open door decides
        # which contents the frames show
        for i in np.flatnonzero(shown & decisive):
            if FACTS[i].predicate in ("in", "on", "holding"):
                continue
            self._set(int(i), bool(p.p_fact[i] > 0.5), conf[i])
        searched = self._searched(station)
        holding_now = [o.name for o in OBJECTS if self.facts[HOLDING_FACT[o.name]]]
        if not survey and not holding_now and self._something_between_fingers():
            # the fingers hold something the belief does not name: the wrist camera says what
            hs = [HOLDING_FACT[o.name] for o in OBJECTS]
            best = hs[int(np.argmax(p.p_fact[hs]))]
            if p.p_fact[best] > 0.5:
                holding_now = [FACTS[best].args[0]]
                self._set(best, True, conf[best])
        for o in OBJECTS:
            loc = LOCATION_FACTS[o.name]
            h = HOLDING_FACT[o.name]
            in_view = bool(shown[loc].any())
            if o.name in holding_now:
                self._set(loc, False, self.confidence[h])
                self.ruled_out[o.name].clear()
                continue
            if in_view:
                best = loc[int(np.argmax(p.p_fact[loc]))]
                if p.p_fact[best] > 0.5:
                    self._set(loc, False, conf[best])
                    self._set(best, True, conf[best])
                    if not survey:
                        self._set(h, False, conf[h])
                    self.ruled_out[o.name].clear()
                    self._place_feature(o.name, p)
                    continue
            # not seen here: no longer believed in a receptacle that was searched
            for i in loc[self.facts[loc]]:
                if _RECEPTACLE_OF_FACT[int(i)] in searched:
                    self._set(int(i), False, 0.0)
            self.ruled_out[o.name] |= searched
        # joint openings of fixtures in view
        est = p.features
        for j, fi in enumerate(FEATURE_TARGET_INDEX):
            name = _TARGET_NAMES[j]
            if name.endswith((".joint", ".control")):
                fact = _JOINT_FACT.get(name)
                if fact is not None and shown[fact]:
                    self.features[fi] = float(np.clip(est[j], 0.0, 1.0))

    def _place_feature(self, obj: str, p) -> None:
        for c in ("x", "y", "z"):
            j = _TARGET_POS[f"{obj}.{c}"]
            self.features[FEATURE_INDEX[f"{obj}.{c}"]] = float(p.features[j])

    def _searched(self, station: str | None) -> set[str]:
        """The receptacles whose contents this capture shows: those of the station looked at,
        surfaces and open containers (a closed door hides what is inside)."""
        if station is None:
            return set()
        out = set()
        for r in RECEPTACLES:
            if r.station != station:
                continue
            if r.openable and not self.facts[FACT_INDEX[f"open({r.name})"]]:
                continue
            out.add(r.name)
        return out

    def _set(self, idx, value: bool, conf) -> None:
        self.facts[idx] = value
        self.confidence[idx] = conf

    def _exists(self, o) -> bool:
        return o.slice_of is None or bool(self.facts[FACT_INDEX[f"sliced({o.slice_of})"]])

    def _hypothesise(self) -> None:
        """Objects with no known place get the most probable receptacle not yet searched."""
        for o in OBJECTS:
            loc = LOCATION_FACTS[o.name]
            if self.facts[HOLDING_FACT[o.name]] or self.facts[loc].any() or not self._exists(o):
                continue
            prior = self.location_prior.get(o.name, {})
            if all(_RECEPTACLE_OF_FACT[FACT_INDEX[k]] in self.ruled_out[o.name] for k in prior):
                # every usual place was searched: any container not yet looked into
                prior = {f"in({o.name},{r.name})": 1.0 for r in RECEPTACLES
                         if r.kind.value == "container" and r.name not in self.ruled_out[o.name]}
            best, best_p = None, 0.0
            total = sum(v for k, v in prior.items()
                        if _RECEPTACLE_OF_FACT[FACT_INDEX[k]] not in self.ruled_out[o.name])
            for key, v in prior.items():
                if _RECEPTACLE_OF_FACT[FACT_INDEX[key]] in self.ruled_out[o.name]:
                    continue
                if v > best_p:
                    best, best_p = key, v
            if best is not None:
                i = FACT_INDEX[best]
                self._set(i, True, best_p / total if total > 0 else 0.0)
                # where it is believed to be: the middle of that receptacle (the kitchen's map)
                centre = self.kitchen.region_frame(_RECEPTACLE_OF_FACT[i])[0]
                j = FEATURE_INDEX[f"{o.name}.x"]
                self.features[j:j + 3] = centre

    def _settle(self) -> None:
        """What the kitchen's standing conditions make true (the rules of
        :mod:`uamcts.sim.object_states`, applied to the belief): cold in the closed fridge,
        hot in the running microwave or on a burner that is on, clean under the running tap."""
        f = self.facts

        def holds(key: str) -> bool:
            return bool(f[FACT_INDEX[key]])

        for o in OBJECTS:
            if not self._exists(o):
                continue
            if o.coolable and holds(f"in({o.name},fridge)") and not holds("open(fridge)"):
                self._set_derived(f"cold({o.name})", f"in({o.name},fridge)")
            if o.heatable:
                if (holds(f"in({o.name},microwave)") and holds("is_on(microwave)")
                        and not holds("open(microwave)")):
                    self._set_derived(f"hot({o.name})", f"in({o.name},microwave)")
                for b in ("burner_left", "burner_right"):
                    if holds(f"on({o.name},{b})") and holds(f"is_on({b})"):
                        self._set_derived(f"hot({o.name})", f"on({o.name},{b})")
            if o.cleanable and holds(f"in({o.name},sink_basin)") and holds("is_on(faucet)"):
                self._set_derived(f"clean({o.name})", f"in({o.name},sink_basin)")

    def _set_derived(self, key: str, because: str) -> None:
        i = FACT_INDEX[key]
        if not self.facts[i]:
            self._set(i, True, self.confidence[FACT_INDEX[because]])


def _joint_facts() -> dict[str, int]:
    out = {}
    for name in _TARGET_NAMES:
        ent, _, what = name.partition(".")
        if what == "joint":
            out[name] = FACT_INDEX[f"open({ent})"]
        elif what == "control":
            out[name] = FACT_INDEX[f"is_on({ent})"]
    return out


from uamcts.models.perception.network import FEATURE_TARGETS as _TARGET_NAMES  # noqa: E402

_TARGET_POS = {n: j for j, n in enumerate(_TARGET_NAMES)}
_JOINT_FACT = _joint_facts()

__all__ = ["LOCATION_FACTS", "StateEstimator"]
