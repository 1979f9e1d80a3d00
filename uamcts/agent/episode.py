"""The closed loop of Algorithm 1 / Fig. 1: observe in the world, plan in imagination, execute the
root action, replan.

:class:`Agent` holds what lives across episodes (the loaded world model, scorer and prior
backends); :meth:`Agent.run_episode` plays one seeded episode and returns an
:class:`EpisodeResult` with one :class:`StepRecord` per executed primitive.

An episode ends on success, at ``max_steps``, or in an unrecoverable state. "Unrecoverable" is
decided by the evaluation's REFEREE, not by the agent: the symbolic domain proves from the facts
read in physics that no action sequence reaches the goal any more (say the apple fell behind the
trash can where nothing can reach it), or the simulation became unstable. The agent itself only
sees the observed State and its models.

Real failures are remembered: an action that failed in the world from some observed facts is not
chosen again from the same facts more than ``retry_limit`` times (the planner's root mask), and
the imagination agrees (:class:`uamcts.agent.bindings.ExperiencedWorldModel`: from those facts the
action is imagined to fail). The network itself is not retrained online. Two more root masks
narrow each choice without ever emptying it: an action imagined to change nothing
(``mask_no_ops``) and one back to facts already observed ``revisit_limit`` times.
"""

from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from uamcts.agent.metrics import FEASIBILITY_KINDS
from uamcts.agent.bindings import (BoundPrior, BoundScorer, ExperiencedWorldModel,
                                   KitchenTaskModel, task_view)
from uamcts.agent.config import AgentConfig
from uamcts.agent.perception import belief_diff, belief_errors
from uamcts.agent.worlds import make_world
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS

#: Violation kinds that count as feasibility violations in Table I (timeouts and simulator
#: instability are failures of the executor, counted separately).


@dataclass
class StepRecord:
    step: int
    action: int
    action_name: str
    success: bool
    violation: str | None
    detail: str
    simulations: int
    stop_reason: str
    phi: float | None          # the scorer's Phi(s) at the root (None: method without a scorer)
    u_wm: float                # the world model's disagreement on the chosen action
    u_vlm: float | None        # the scorer's uncertainty at the root
    u_pi: float | None         # the prior's entropy at the root
    prior: float | None        # P(chosen action | root)
    p_success: float           # the world model's belief that the action succeeds
    q: float | None            # Q(root, chosen action)
    visits: int                # N(root, chosen action)
    progress: float            # checklist progress after the step (REFEREE: read from physics)
    plan_wall_s: float
    exec_wall_s: float
    physics_steps: int
    imagined_match: bool       # the observed next facts equal the world model's prediction
    u_goal: float | None = None  # 1 - the grounder's confidence in the goal it planned for
    #: the state estimator's uncertainty over the goal's facts after the step (None: privileged
    #: perception), and the facts its belief got wrong (REFEREE: judged on the simulator's facts)
    u_state: float | None = None
    belief_errors: int | None = None
    belief_diff: list[str] | None = None  # "+f" believed but false, "-f" true but not believed

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class EpisodeResult:
    task: str
    method: str
    seed: int
    success: bool
    steps: int
    simulations: int
    violations: int
    feasibility_violations: int
    violation_kinds: dict[str, int]
    end_reason: str            # success | step_limit | unrecoverable | believed_done |
                               # not_understood | backend_error
    wall_time_s: float
    plan_wall_s: float
    exec_wall_s: float
    sim_time_s: float
    world: str
    layout: str
    robot: str
    instruction: str
    backends: dict[str, Any]
    config_hash: str
    trace: list[StepRecord] = field(default_factory=list)
    #: the goal the agent understood and planned for (``uamcts.domain.goals.goal_to_dict``), the
    #: grounder's confidence, and whether it is the task's true goal (REFEREE: only the
    #: evaluation knows the true goal)
    goal: dict[str, Any] | None = None
    goal_confidence: float | None = None
    goal_correct: bool | None = None
    grounder: str | None = None
    #: per backend kind (prior, scorer, grounder): calls, fallbacks by reason, ... this episode
    backend_usage: dict[str, Any] = field(default_factory=dict)

    def to_dict(self, trace: bool = True) -> dict[str, Any]:
        d = asdict(self)
        if not trace:
            d.pop("trace")
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "EpisodeResult":
        d = dict(d)
        d["trace"] = [StepRecord(**s) for s in d.get("trace", [])]
        return cls(**d)


StepCallback = Callable[[StepRecord, Any], None]


class Agent:
    """The uncertainty-aware MCTS agent of the paper over one configuration.

    ``Agent(config)`` loads the world model and builds the scorer and prior backends once; they
    are bound to each episode's task in :meth:`run_episode`.
    """

    def __init__(self, config: AgentConfig | None = None):
        from uamcts.models import make_prior, make_scorer
        from uamcts.models.world_model import load_world_model

        self.config = config or AgentConfig()
        cfg = self.config
        self.world_model = load_world_model(cfg.world_model)
        strict = {"strict": True} if cfg.strict_backends else {}
        self.scorer = (make_scorer(cfg.scorer, **{**cfg.scorer_options, **strict})
                       if cfg.uses_scorer else None)
        self.prior = (make_prior(cfg.prior, **{"entropy_unit": "normalized", **cfg.prior_options,
                                               **strict})
                      if cfg.uses_prior else None)
        from uamcts.models.grounders import make_grounder

        self.grounder = make_grounder(cfg.grounder, **{**cfg.grounder_options, **strict})
        from uamcts.agent.perception import make_perception

        self.perception = make_perception(cfg.perception, cfg.world)
        self._world = None
        self.initial_state = None
        self.first_search = None
        self.trees: list = []

    def backends(self) -> dict[str, Any]:
        """What results record about the models (labels say what is privileged)."""
        out: dict[str, Any] = {"world_model": self.world_model.source,
                               "world": self.config.world}
        if self.scorer is not None:
            out["scorer"] = self.scorer.label
        if self.prior is not None:
            out["prior"] = self.prior.name
        out["grounder"] = self.grounder.name
        # success is judged on the world's facts: read from the simulator in physics (privileged
        # ground truth), the symbolic world's own state otherwise
        out["referee"] = ("symbolic domain on facts read from physics (privileged, evaluation only)"
                          if self.config.world == "physics" else
                          "symbolic domain on the symbolic world's own facts (evaluation only)")
        # what the agent itself is given that a real robot would not have: named here, so every
        # row and table says it
        out["perception"] = self.perception.label
        if self.config.world == "physics":
            out["grasp"] = _grasp_label(self.config.grasp_mode())
        return out

    def world(self):
        if self._world is None:
            c = self.config
            self._world = make_world(c.world, c.kitchen_config(), c.skill_config())
        return self._world

    def _imagined_renderer(self, world):
        """For scorers that read pixels: imagined states rendered in a scratch kitchen."""
        if self.scorer is None or not getattr(self.scorer, "accepts_images", False):
            return None
        if getattr(self, "_renderer", None) is None:
            from uamcts.sim.imagine import ImaginedRenderer

            self._renderer = ImaginedRenderer(self.config.layout, self.config.robot,
                                              width=128, like=getattr(world, "kitchen", None))
        return self._renderer

    def _frame_source(self, world):
        """For scorers that read the robot's cameras: real frames of the observed state, and
        imagined states rendered by the same cameras in a scratch kitchen."""
        if self.scorer is None or not getattr(self.scorer, "accepts_frames", False):
            return None
        kitchen = getattr(world, "kitchen", None)
        if kitchen is None:
            from uamcts.errors import ConfigError

            raise ConfigError(f"the {self.scorer.name} scorer reads the robot's cameras: it "
                              "needs the physics world")
        if getattr(self, "_frames", None) is None or self._frames.kitchen is not kitchen:
            from uamcts.agent.bindings import FrameSource

            self._frames = FrameSource(kitchen, self.scorer.size)
        return self._frames

    def close(self) -> None:
        if getattr(self, "_frames", None) is not None:
            self._frames.close()
            self._frames = None
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None
        if self._world is not None:
            self._world.close()
            self._world = None
        for m in (self.scorer, self.prior, self.grounder, self.perception):
            close = getattr(m, "close", None)
            if close:
                close()

    # ------------------------------------------------------------------------------------------
    def ground(self, instruction: str, observation=None):
        """What the agent's grounder understands ``instruction`` to ask for (a
        :class:`uamcts.models.grounders.Grounding`)."""
        return self.grounder.ground(instruction, observation)

    def run_episode(self, task, seed: int, *, instruction: str | None = None,
                    on_step: StepCallback | None = None, keep_trees: bool = False) -> EpisodeResult:
        """Play one episode of ``task`` (a Task or an id) from ``seed``; never raises for a failed
        primitive (every failure is a recorded outcome).

        The agent is told ``instruction`` (the task's own text unless given) and plans for the
        goal its grounder reads from it and from the first observation; the task's true goal
        is the REFEREE's, used only to judge success and to end an unrecoverable episode. An
        instruction from which no goal is read ends the episode at once (``not_understood``);
        when the agent's own goal holds but the true one does not, it has nothing left to do
        (``believed_done``)."""
        from uamcts.planner import Planner
        from uamcts.domain.goals import goal_to_dict, same_goal
        from uamcts.domain.tasks import get_task

        task = get_task(task) if isinstance(task, str) else task
        cfg = self.config
        pcfg = cfg.planner_config()
        world = self.world()
        usage_before = self._usage()
        max_steps = cfg.max_steps or (2 * _optimal_length(task, cfg.layout, seed) + 10)
        planner = Planner(pcfg)
        rng = np.random.default_rng([int(seed), 104729])
        t_start = time.perf_counter()
        # the simulator's state is the REFEREE's; the agent plans from its perception's state
        true_state = world.reset(task, int(seed))
        perception = self.perception
        state = perception.reset(world, true_state)
        told = instruction if instruction else task.instruction
        grounding = self.ground(told, state)
        goal = grounding.goal
        u_goal = grounding.u_goal
        view = task_view(task, instruction, understood_goal=goal)
        task_model = KitchenTaskModel(goal, u_goal) if goal is not None else None
        frame_source = self._frame_source(world)
        scorer = (BoundScorer(self.scorer, view, self._imagined_renderer(world), frames=frame_source)
                  if self.scorer is not None else None)
        if frame_source is not None:
            frame_source.observe(state)
        prior = BoundPrior(self.prior, view) if self.prior is not None else None
        kitchen = getattr(world, "kitchen", None)  # None in a world without physics
        if scorer is not None and scorer.renderer is not None and kitchen is not None:
            scorer.renderer.copy_episode(kitchen)
        self.initial_state = state
        self.first_search = None
        failed: dict[bytes, dict[int, int]] = {}
        imagination = ExperiencedWorldModel(self.world_model, failed, cfg.retry_limit)
        trace: list[StepRecord] = []
        observed: dict[bytes, int] = {state.key: 1}  # observed facts -> times observed
        self.trees = []
        end_reason = "step_limit"
        plan_s = exec_s = 0.0
        sim_steps = 0
        goal_facts = () if goal is None else _goal_fact_indices(goal)
        if task.is_success(true_state):
            end_reason = "success"
        elif goal is None:
            end_reason = "not_understood"
        def root_mask(state):
            def narrow(legal, imagined_next):
                if cfg.mask_no_ops:
                    legal = _narrowed(legal, _no_op_mask(imagined_next, state))
                if cfg.revisit_limit:
                    legal = _narrowed(legal, _revisit_mask(imagined_next, observed,
                                                           cfg.revisit_limit))
                return legal
            return narrow if (cfg.mask_no_ops or cfg.revisit_limit) else None

        for step in range(max_steps if end_reason == "step_limit" else 0):
            if goal.satisfied(state.facts):
                end_reason = "believed_done"  # the agent's goal holds; the referee's does not
                break
            legal = np.ones(NUM_ACTIONS, dtype=bool)
            for a, n in failed.get(state.key, {}).items():
                if n > cfg.retry_limit:
                    legal[a] = False
            # an episode is only unrecoverable when every action has failed past the retry
            # limit: the agent's own masks (root_mask) narrow the choice, never empty it
            if not legal.any():
                end_reason = "unrecoverable"
                break
            t0 = time.perf_counter()
            # the search imagines every action from here once; the masks and this step's record
            # read what it saw (the correction only touches actions the root mask excludes, so
            # the chosen action's entry is the network's own belief)
            result = planner.search(state, imagination, scorer, prior, task=task_model,
                                    rng=rng, legal=legal, root_mask=root_mask(state),
                                    record_root=True)
            a = int(result.action)
            root = result.root
            all_next, all_p, all_u = root.next_states, root.p_success, root.u_wm
            if self.first_search is None:
                # a copy: the planner re-roots and grows this tree in the next decisions
                self.first_search = copy.deepcopy(result)
            phi, u_vlm, u_pi = root.phi, root.u_vlm, root.u_pi
            p_a = None if root.prior is None else float(root.prior[a])
            if phi is None and scorer is not None:  # a method whose search reads no Phi
                ph, uv = scorer.score([state])
                phi, u_vlm = float(ph[0]), float(uv[0])
            if root.prior is None and prior is not None:  # a method whose search reads no prior
                probs, up = prior.distribution(state)
                u_pi, p_a = float(up), float(probs[a])
            t1 = time.perf_counter()
            if keep_trees:
                self.trees.append(copy.deepcopy(result.tree))
            true_next, outcome = world.step(a)
            next_state = perception.update(world, a, outcome, true_next)
            t2 = time.perf_counter()
            plan_s += t1 - t0
            exec_s += t2 - t1
            sim_steps += int(outcome.physics_steps)
            kind = outcome.violation.value if outcome.violation is not None else None
            if not outcome.success:
                tried = failed.setdefault(state.key, {})
                tried[a] = tried.get(a, 0) + 1
                # the world surprised the model: its tree (which may hold the unchanged state as
                # an imagined child, and knows nothing of the root mask) is not reused
                planner.reset()
            q = result.q[a]
            rec = StepRecord(
                step=step, action=a, action_name=ACTIONS[a].name, success=bool(outcome.success),
                violation=kind, detail=outcome.detail, simulations=int(result.simulations_used),
                stop_reason=result.stop_reason, phi=phi, u_wm=float(all_u[a]), u_vlm=u_vlm,
                u_pi=u_pi, prior=p_a, p_success=float(all_p[a]),
                q=None if not np.isfinite(q) else float(q), visits=int(result.visits[a]),
                progress=float(task.checklist_progress(true_next)), plan_wall_s=t1 - t0,
                exec_wall_s=t2 - t1, physics_steps=int(outcome.physics_steps),
                imagined_match=bool(np.array_equal(all_next[a].facts, next_state.facts)),
                u_goal=u_goal, u_state=perception.uncertainty(goal_facts),
                belief_errors=(None if perception.name == "privileged"
                               else belief_errors(next_state, true_next)),
                belief_diff=(None if perception.name == "privileged"
                             else belief_diff(next_state, true_next)))
            trace.append(rec)
            if on_step is not None:
                on_step(rec, world)
            state, true_state = next_state, true_next
            if frame_source is not None:
                frame_source.observe(state)
            observed[state.key] = observed.get(state.key, 0) + 1
            if task.is_success(true_state):
                end_reason = "success"
                break
            if kind == "sim_unstable" or (not outcome.success
                                          and not _goal_reachable(true_state, task)):
                end_reason = "unrecoverable"
                break
        kinds: dict[str, int] = {}
        for r in trace:
            if r.violation:
                kinds[r.violation] = kinds.get(r.violation, 0) + 1
        return EpisodeResult(
            task=task.id, method=cfg.method, seed=int(seed), success=end_reason == "success",
            steps=len(trace), simulations=sum(r.simulations for r in trace),
            violations=sum(kinds.values()),
            feasibility_violations=sum(n for k, n in kinds.items() if k in FEASIBILITY_KINDS),
            violation_kinds=kinds, end_reason=end_reason,
            wall_time_s=time.perf_counter() - t_start, plan_wall_s=plan_s, exec_wall_s=exec_s,
            sim_time_s=sim_steps * _timestep(world), world=world.name, layout=cfg.layout,
            robot=cfg.robot, instruction=view.instruction, backends=self.backends(),
            config_hash=cfg.config_hash(), trace=trace,
            goal=None if goal is None else goal_to_dict(goal),
            goal_confidence=float(grounding.confidence),
            goal_correct=None if goal is None else bool(same_goal(goal, task.goal)),
            grounder=grounding.grounder, backend_usage=_usage_delta(usage_before, self._usage()))

    def _usage(self) -> dict[str, Any]:
        """Each backend's counters now (calls, fallbacks by reason, ...)."""
        out = {}
        for kind, m in (("prior", self.prior), ("scorer", self.scorer), ("grounder", self.grounder)):
            if m is None:
                continue
            usage = getattr(m, "usage", None)  # a user's own backend may count nothing
            if callable(usage):
                out[kind] = usage()
        return out


def _usage_delta(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """What each backend kind counted during one episode."""
    from uamcts.models.backend import usage_delta

    return {kind: usage_delta(before.get(kind, {}), u) for kind, u in after.items()}


def _no_op_mask(imagined_next, state) -> np.ndarray:
    """False for actions whose imagined next facts are the observed ones: by the agent's own
    model such an action changes nothing, so executing it can only cost time or, where the model
    doubts it, a violation (closing a door it has just closed)."""
    return np.array([s.key != state.key for s in imagined_next], dtype=bool)


def _revisit_mask(imagined_next, seen: dict, limit: int) -> np.ndarray:
    """False for actions whose imagined next facts have been observed ``limit`` times already."""
    return np.array([seen.get(s.key, 0) < limit for s in imagined_next], dtype=bool)


def _narrowed(legal: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``legal & mask``, or ``legal`` unchanged where that would leave no action."""
    both = legal & mask
    return both if both.any() else legal


def _goal_fact_indices(goal) -> tuple[int, ...]:
    """The facts a goal names (its true and false literals; the tidy clause's doors and
    appliances)."""
    from uamcts.domain.vocabulary import FACT_INDEX

    keys = list(getattr(goal, "true", ())) + list(getattr(goal, "false", ()))
    return tuple(FACT_INDEX[k] for k in keys if k in FACT_INDEX)


def _grasp_label(grasp: str) -> str:
    from uamcts.skills.config import GraspMode

    mode = GraspMode(grasp)
    if mode is GraspMode.ASSISTED:
        return "assisted (simulator assist: a weld holds what both finger pads touch)"
    return f"{mode.value} (friction only)"


def _timestep(world) -> float:
    kitchen = getattr(world, "kitchen", None)
    return float(kitchen.model.opt.timestep) if kitchen is not None else 0.0


def _optimal_length(task, layout: str, seed: int) -> int:
    from uamcts.domain.initial import sample_initial
    from uamcts.domain.astar import search

    facts = sample_initial(task, layout, np.random.default_rng(int(seed))).facts()
    try:
        return search(facts, task).length
    except Exception:  # noqa: BLE001 - a limit falls back to the generic cap
        return 25


def _goal_reachable(state, task) -> bool:
    """REFEREE (privileged, evaluation only): can any action sequence still reach the goal?"""
    from uamcts.domain.astar import NoPlanError, SearchLimitError, search

    try:
        search(state.facts, task, max_nodes=50_000)
    except NoPlanError:
        return False
    except SearchLimitError:
        return True
    return True


__all__ = ["Agent", "EpisodeResult", "FEASIBILITY_KINDS", "StepRecord"]
