"""`AgentConfig`: one object with everything an episode depends on (hashed into results).

The four methods of Table I are the planner presets of :mod:`uamcts.planner.config`; the agent
lays a named profile over them (``planner_profile``: ``agent`` by default, the same search
machinery and stopping rule for every method; ``paper`` for the presets as written), so the
methods differ only where the paper's ablations differ: the prior, the shaping and their
uncertainties.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass, field
from numbers import Integral, Real
from typing import Any

from uamcts.errors import ConfigError, UnknownNameError
from uamcts.planner.config import (DEFAULT_SIMULATIONS, PRESETS, PROFILES, PlannerConfig,
                                   hashed_fields, preset)

METHODS: tuple[str, ...] = tuple(PRESETS)


def methods_in_order(names) -> list[str]:
    """``names`` (any iterable, repeats allowed) once each: Table I's methods in their order,
    then any other names sorted."""
    seen = set(names)
    return [m for m in METHODS if m in seen] + sorted(seen - set(METHODS))

#: The ``agent`` profile's settings (:data:`uamcts.planner.config.PROFILES`, where each is
#: explained): what AgentConfig lays over every method's preset unless ``planner_profile`` says
#: ``paper``.
AGENT_PLANNER_DEFAULTS: dict[str, Any] = PROFILES["agent"]


@dataclass(frozen=True)
class AgentConfig:
    """An episode's configuration.

    method          ``wm``, ``wm+vlm``, ``wm+llm`` or ``full`` (Table I)
    num_simulations the simulation budget B per decision
    max_steps       executed primitives before the episode is cut (None: 2 x the optimal plan
                    length of the task + 10)
    world           ``physics`` (the real world of the evaluation) or ``symbolic`` (no physics)
    layout, robot   the kitchen
    scorer          progress scorer backend (:func:`uamcts.models.make_scorer`); default the
                    ``learned`` scorer (trained on the task family, never on T1-T5); ``oracle``
                    is privileged and labelled so in every result
    prior           action prior backend (:func:`uamcts.models.make_prior`); default ``learned``
    scorer_options, prior_options   keyword arguments of the backends (for example
                    ``{"temperature": 2.0}`` for the learned prior, ``{"noise": 0.1}`` for the
                    oracle)
    world_model     checkpoint directory or file (None: the shipped default)
    retry_limit     how often the agent may try an action again after it failed in physics from
                    the same observed facts (0: never again in that state)
    revisit_limit   an action whose imagined next facts the agent has already observed this many
                    times in the episode is masked at the root (breaks go-away-and-back loops;
                    0: off)
    mask_no_ops     an action whose imagined next facts are the observed facts is masked at the
                    root: the agent's own model says it changes nothing. A strong prior still
                    proposes such actions (close(fridge) right after closing it: P 0.5-0.9), and
                    where the world model doubts them they were most of the violations of the
                    1,000-episode physics run (docs/agent.md)
    planner_profile the named profile laid over the method's planner preset
                    (:data:`uamcts.planner.config.PROFILES`): ``agent`` (default: pruning,
                    feasible rollouts, subtree reuse, the adaptive stop, the cache, uncertainty
                    scales 0.1, immediate first-play values) or ``paper`` (Algorithm 1 as
                    written). In config.json and the hash only when not ``agent``
    planner         overrides of the method's planner config (field -> value), over the profile
    timestep        the physics step in seconds (None: the kitchen's default, 4 ms; 0.002 gives
                    the physics of the tables kept before commit ee7c9c0). It is resolved into
                    the hashed configuration, so a directory of 2 ms episodes is never resumed
                    with 4 ms ones under the same hash
    strict_backends a backend that falls back (an endpoint that failed, answered garbage or
                    whose circuit breaker is open) raises instead of answering with its
                    fallback: the episode ends with ``end_reason: "backend_error"`` rather than
                    planning on a uniform prior unnoticed. In config.json and the hash only when
                    True, so every configuration from before the field keeps its hash
    grasp           how the hand holds in physics (:class:`uamcts.skills.config.GraspMode`):
                    ``physical`` (friction only: what None means in physics, the default) or
                    ``assisted`` (a weld once both finger pads touch: a simulator assist, named
                    so in every row). Not a setting of the symbolic world (None there). In
                    config.json and the hash when ``physical``; ``assisted``, the default of
                    the runs kept before, is left out so that they keep their hashes
    grounder        the goal grounder that reads the instruction
                    (:func:`uamcts.models.grounders.make_grounder`: ``rules``, ``embedding``,
                    ``openai``, ``llamacpp``, ``hf``, ``cascade``); the planner's reward and
                    terminal test are the goal it understood, never the task's own. ``grounder_options`` are its
                    keyword options (``{"threshold": 0.5}``). Default ``cascade``. The grounder
                    is in config.json and the hash by name, except ``rules`` (the default of the
                    runs kept before, so that they keep their hashes); the options only when
                    given

    perception      what the agent plans from (:mod:`uamcts.agent.perception`): ``privileged``
                    (default: the simulator's state, named so in every row) or ``learned`` (the
                    robot's head and wrist cameras through the trained perception network and
                    the state estimator; physics only). In config.json and the hash only when
                    not ``privileged``

    Fields are checked by type on construction: an unknown or ill-typed one is a
    :class:`ConfigError` naming it (and the valid fields), never a bare TypeError.
    """

    method: str = "full"
    num_simulations: int = DEFAULT_SIMULATIONS
    max_steps: int | None = None
    world: str = "physics"
    layout: str = "galley"
    robot: str = "Panda"
    scorer: str = "learned"
    prior: str = "learned"
    world_model: str | None = None
    scorer_options: dict[str, Any] = field(default_factory=dict)
    prior_options: dict[str, Any] = field(default_factory=dict)
    retry_limit: int = 1
    revisit_limit: int = 2
    mask_no_ops: bool = True
    planner_profile: str = "agent"
    planner: dict[str, Any] = field(default_factory=dict)
    timestep: float | None = None
    strict_backends: bool = False
    grasp: str | None = None
    grounder: str = "cascade"
    grounder_options: dict[str, Any] = field(default_factory=dict)
    perception: str = "privileged"

    def __post_init__(self) -> None:
        from uamcts.agent.worlds import WORLDS

        self._check_types()
        from uamcts.models import PRIOR_NAMES, SCORER_NAMES
        from uamcts.domain.layout_names import LAYOUT_NAMES
        from uamcts.sim.robots import robot_spec

        if self.method not in METHODS:
            raise UnknownNameError("method", self.method, METHODS)
        if self.world not in WORLDS:
            raise UnknownNameError("world", self.world, WORLDS)
        if self.layout not in LAYOUT_NAMES:
            raise UnknownNameError("layout", self.layout, LAYOUT_NAMES)
        robot_spec(self.robot)
        if self.scorer not in SCORER_NAMES:
            raise UnknownNameError("scorer", self.scorer, SCORER_NAMES)
        if self.prior not in PRIOR_NAMES:
            raise UnknownNameError("prior", self.prior, PRIOR_NAMES)
        from uamcts.models.grounders import GROUNDER_NAMES

        if self.grounder not in GROUNDER_NAMES:
            raise UnknownNameError("grounder", self.grounder, GROUNDER_NAMES)
        if int(self.num_simulations) < 1:
            raise ConfigError(f"num_simulations must be >= 1, got {self.num_simulations}")
        if self.max_steps is not None and int(self.max_steps) < 1:
            raise ConfigError(f"max_steps must be >= 1, got {self.max_steps}")
        if int(self.retry_limit) < 0:
            raise ConfigError(f"retry_limit must be >= 0, got {self.retry_limit}")
        if not isinstance(self.mask_no_ops, bool):
            raise ConfigError(f"mask_no_ops must be true or false, got {self.mask_no_ops!r}")
        if int(self.revisit_limit) < 0:
            raise ConfigError(f"revisit_limit must be >= 0, got {self.revisit_limit}")
        if self.timestep is not None:
            from uamcts.sim.kitchen import timestep_problem

            problem = timestep_problem(self.timestep)
            if problem:
                raise ConfigError(problem)
            if self.world != "physics":
                raise ConfigError(f"timestep is a setting of the physics world; the {self.world} "
                                  "world has no physics step")
        if self.grasp is not None:
            if self.grasp not in GRASP_MODES:
                raise UnknownNameError("grasp mode", self.grasp, GRASP_MODES)
            if self.world != "physics":
                raise ConfigError(f"grasp is a setting of the physics world; the {self.world} "
                                  "world has no hand")
        if self.scorer == "frames" and self.world != "physics" and self.uses_scorer:
            raise ConfigError(f"the frames scorer reads the robot's cameras: the {self.world} "
                              "world has none")
        if self.perception not in PERCEPTIONS:
            raise UnknownNameError("perception", self.perception, PERCEPTIONS)
        if self.perception != "privileged" and self.world != "physics":
            raise ConfigError(f"learned perception needs the physics world: the {self.world} "
                              "world has no cameras")
        if self.planner_profile not in PROFILES:
            raise UnknownNameError("planner profile", self.planner_profile, PROFILES)
        self.planner_config()  # validates the overrides
        self._check_backend_options()

    def _check_types(self) -> None:
        """Each field's value against its annotation: first, so that the checks below (and
        the planner's ``**`` of the overrides) never meet a string for a number."""
        for f in dataclasses.fields(self):
            kinds = _FIELD_TYPES.get(f.name)
            if kinds is None:  # a field without an entry yet is checked where it is used
                continue
            v = getattr(self, f.name)
            ok = any(v is None if k is None else
                     (isinstance(v, k) and not (k in _NUMBERS and isinstance(v, bool)))
                     for k in kinds)
            if not ok:
                wanted = " or ".join(_TYPE_WORDS[k] for k in kinds)
                raise ConfigError(f"AgentConfig field {f.name} must be {wanted}, got {v!r}")
        clash = sorted(set(self.planner) & _OWN_FIELDS)
        if clash:
            raise ConfigError(
                f"planner override {clash[0]!r} is an AgentConfig field, not a planner override: "
                f"give it as {clash[0]}=... (on the command line --simulations); the planner "
                f"overrides are the other fields of PlannerConfig")

    def _check_backend_options(self) -> None:
        """Misspelt backend options are an error here, before any episode starts (the backends
        are built in the worker processes)."""
        from uamcts.models.options import check_options
        from uamcts.models.priors.base import prior_class
        from uamcts.models.scorers.base import scorer_class

        for kind, name, options, cls in (("prior", self.prior, self.prior_options, prior_class),
                                         ("scorer", self.scorer, self.scorer_options, scorer_class)):
            if not isinstance(options, dict):
                raise ConfigError(f"{kind}_options must be a dict of keyword options, got {options!r}")
            if options:
                check_options(kind, name, cls(name), options)

    def planner_config(self) -> PlannerConfig:
        return preset(self.method, self.planner_profile,
                      **{**self.planner, "num_simulations": int(self.num_simulations)})

    @property
    def uses_scorer(self) -> bool:
        return self.planner_config().beta > 0 or self.planner_config().lambda_vlm > 0

    @property
    def uses_prior(self) -> bool:
        return self.planner_config().use_prior

    def replace(self, **changes: Any) -> "AgentConfig":
        return dataclasses.replace(self, **changes)

    def kitchen_config(self):
        """The :class:`uamcts.sim.kitchen.KitchenConfig` of this configuration: the one owner of
        the layout, the robot and the physics step from here down (the world, the kitchen)."""
        from uamcts.sim.kitchen import KitchenConfig

        step = {} if self.timestep is None else {"timestep": float(self.timestep)}
        return KitchenConfig(layout=self.layout, robot=self.robot, **step)

    def grasp_mode(self) -> str | None:
        """How the hand holds in this configuration: ``grasp``, else :data:`DEFAULT_GRASP` in
        physics; None in the symbolic world (no hand)."""
        if self.world != "physics":
            return None
        return DEFAULT_GRASP if self.grasp is None else self.grasp

    def skill_config(self):
        """The :class:`uamcts.skills.config.SkillConfig` of this configuration (None in the
        symbolic world: no skills run there)."""
        if self.world != "physics":
            return None
        from uamcts.skills.config import SkillConfig

        return SkillConfig(grasp_mode=self.grasp_mode())

    def physics_timestep(self) -> float | None:
        """The physics step the episode runs at (None in the symbolic world: no physics)."""
        if self.world != "physics":
            return None
        return float(self.kitchen_config().timestep)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        # resolved, then left out where it says what the runs kept before assumed (no hand in the
        # symbolic world, a weld in physics), so that they keep their hashes
        d["grasp"] = self.grasp_mode()
        if d["grasp"] in (None, "assisted"):
            del d["grasp"]
        # the grounder: ``rules``, the default of the runs kept before, is left out (the cascade
        # reads every canonical instruction as the rules do, and is hashed by name)
        if d["grounder"] == "rules":
            del d["grounder"]
        for name, default in (("strict_backends", False),
                              ("grounder_options", {}), ("planner_profile", "agent"),
                              ("perception", "privileged")):
            if d[name] == default:
                # left out at its default, so config.json and the hash of every configuration
                # written before the field existed stay as they were
                del d[name]
        d["planner_resolved"] = self.planner_config().to_dict()
        d["timestep"] = self.physics_timestep()  # resolved: the default's value is hashed
        d["motion_revision"] = self.motion_revision()
        return d

    def motion_revision(self) -> int | None:
        """The skills' ``MOTION_REVISION`` the physics episode moves by (None in the symbolic
        world): hashed, so rows of an earlier revision are run again, not counted as done."""
        if self.world != "physics":
            return None
        from uamcts.skills.motion import MOTION_REVISION

        return MOTION_REVISION

    def config_hash(self) -> str:
        """A short hash of everything that changes an episode's result."""
        d = self.to_dict()
        # without the planner fields added later that are at their old behaviour, so a run
        # directory written before them still resumes
        d["planner_resolved"] = hashed_fields(d["planner_resolved"])
        blob = json.dumps(d, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


#: the skills' grasp modes (``uamcts.skills.config.GraspMode``), named here so that a configuration
#: of the symbolic world never imports the physics stack
GRASP_MODES = ("assisted", "physical")
#: the grasp of a physics episode that names none: friction only, as a real arm holds
DEFAULT_GRASP = "physical"
#: what the agent plans from (``uamcts.agent.perception``), named here for the same reason
PERCEPTIONS = ("privileged", "learned")

#: each field's accepted types (None: the value None). Integral and Real, not int and float:
#: numpy's integers are no ``int`` and were always accepted; a bool is never a number here
_FIELD_TYPES: dict[str, tuple] = {
    "method": (str,), "num_simulations": (Integral,), "max_steps": (Integral, None),
    "world": (str,), "layout": (str,), "robot": (str,), "scorer": (str,), "prior": (str,),
    "world_model": (str, os.PathLike, None), "scorer_options": (dict,), "prior_options": (dict,),
    "retry_limit": (Integral,), "revisit_limit": (Integral,), "mask_no_ops": (bool,),
    "planner_profile": (str,), "planner": (dict,), "timestep": (Real, None), "strict_backends": (bool,),
    "grasp": (str, None), "grounder": (str,), "grounder_options": (dict,), "perception": (str,),
}
_NUMBERS = (Integral, Real)
_TYPE_WORDS = {str: "a string", Integral: "an integer", Real: "a number",
               bool: "true or false", dict: "a dict", os.PathLike: "a path", None: "None"}
#: what the agent sets on the planner itself: never an override (the planner's preset would be
#: given the same keyword twice)
_OWN_FIELDS = frozenset({"num_simulations"})


def _refuse_unknown_fields(init):
    """AgentConfig's generated ``__init__``, with an unknown keyword a ConfigError naming it and
    the valid fields (``dataclasses.replace`` goes through here too)."""
    import functools

    @functools.wraps(init)
    def checked(self, *args, **kwargs):
        names = [f.name for f in dataclasses.fields(AgentConfig)]
        unknown = sorted(set(kwargs) - set(names))
        if unknown:
            raise UnknownNameError("AgentConfig field", unknown[0], names)
        if len(args) > len(names):
            raise ConfigError(f"AgentConfig takes at most {len(names)} positional fields, "
                              f"got {len(args)}")
        init(self, *args, **kwargs)

    return checked


AgentConfig.__init__ = _refuse_unknown_fields(AgentConfig.__init__)  # type: ignore[method-assign]


__all__ = ["AGENT_PLANNER_DEFAULTS", "AgentConfig", "METHODS", "methods_in_order"]
