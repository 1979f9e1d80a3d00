"""`PlannerConfig`: every symbol of Algorithm 1's Require line, plus the switches of the extensions.

The four methods of Table I are the presets in :data:`PRESETS` (the one place they are defined):

=========  =========================================================================
``wm``      world model only: uniform prior, no shaping (beta = 0, alpha = 0),
            only the world model's uncertainty (lambda_vlm = lambda_pi = 0)
``wm+vlm``  + progress shaping by the scorer (Eqs. 1-2) and its uncertainty
``wm+llm``  + the language-model prior P(a|s) and its entropy (no shaping)
``full``    everything: prior, shaping, all three uncertainties, the phi schedule
=========  =========================================================================
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Union

from uamcts.errors import ConfigError, UnknownNameError

PhiSpec = Union[float, str]

PHI_MODES = ("node", "adaptive")
FEASIBILITY_MODES = ("expected", "sample", "ignore")
ROLLOUT_POLICIES = ("uniform", "prior", "feasible")
TERMINAL_POTENTIALS = ("score", "zero")
FIRST_PLAY_MODES = ("q_init", "immediate")
FINAL_ACTION_RULES = ("visits", "secure")


#: B, the simulation budget per decision, when nothing else says (the paper's Table I budget).
#: Written here once: PlannerConfig, the presets, AgentConfig and the CLI's --simulations read it.
DEFAULT_SIMULATIONS = 64


@dataclass(frozen=True)
class PlannerConfig:
    """One object with every knob of the planner; validated on construction (:class:`ConfigError`).

    Algorithm 1 (the paper's symbols):
        num_simulations  B, the simulation budget per decision (>= 1)
        horizon          H, rollout length in the world model (0: no rollout, leaf = bootstrap)
        gamma            discount in (0, 1]
        beta             shaping weight of Eq. 1 (>= 0; 0 disables shaping)
        alpha            terminal bootstrap weight of Eq. 2, in [0, 0.3]
        lambda_wm, lambda_vlm, lambda_pi   uncertainty weights of Eq. 4 (>= 0)
        lambda_goal      beyond the paper (opt-in, default 0): weight of the task's own
                         uncertainty ``task.uncertainty`` (the agent's u_goal = 1 - the goal
                         grounder's confidence) added to every edge's u of Eq. 4: an uncertain
                         goal widens exploration (c_u) and caution (rho) alike
        phi              the schedule value of Eq. 5: a number in [0, 1] (fixed), ``"node"``
                         (phi = Phi(s), the scorer's progress at the node being selected from) or
                         ``"adaptive"`` (Phi(s) corrected by observed uncertainty, an extension)
        rho_max          risk penalty scale, rho(phi) = rho_max * phi (>= 0)
        c_u_max          uncertainty bonus scale, c_u(phi) = c_u_max * (1 - phi) (>= 0)
        c_puct           prior exploration constant (>= 0)
        use_prior        False: search with a uniform P(a|s) and u_pi = 0 whatever prior is given

    Rollout / semantics (what users of mctx and LightZero expect to be able to set):
        feasibility      how p_success enters: ``"expected"`` (a failure ends the imagined
                         trajectory with -violation_penalty, weighted by 1 - p), ``"sample"``
                         (rollouts draw success ~ Bernoulli(p); tree edges use the expectation),
                         ``"ignore"`` (p treated as 1; for ablations)
        violation_penalty   cost of an imagined infeasible action (>= 0)
        rollout_policy   ``"uniform"``, ``"prior"`` (sample the prior at every rollout state) or
                         ``"feasible"`` (uniform over the actions the world model believes
                         feasible, p_success >= max(prune_below, 0.5): one batched world-model
                         call of all A actions per rollout step)
        terminal_potential  Phi of terminal states: ``"score"`` (the scorer's value, as in the
                         paper) or ``"zero"`` (Ng et al.'s condition for exact policy invariance)
        q_init           Q of an unvisited edge
        prune_below      actions whose imagined p_success is below this are not expanded (they
                         become illegal at that node, unless no action would remain); 0 = off.
                         An affordance filter from the world model itself, not from the simulator
        max_depth        deepest tree node that is expanded (deeper leaves: bootstrap only)
        dirichlet_alpha, dirichlet_fraction   AlphaZero root noise (off with fraction 0)

    Extensions beyond the paper (all off by default = the paper's form):
        transpositions   merge nodes with equal state keys (a DAG; the paper's future work)
        reuse_subtree    keep the tree between real steps; the budget counts reused visits
        adaptive_stop    stop when the best root action cannot be overtaken in the budget left,
                         or when the principal variation reaches the goal with confidence
        stop_goal_confidence, stop_min_visits, stop_check_every   its goal test
        batch_size       leaves evaluated per batch (batched world model / scorer calls)
        virtual_loss     the pessimistic value added per pending visit while batching
        cache            memoise prior and scorer calls, and every action's imagined step, by
                         state key (also across searches; exact for a world model whose facts
                         and p_success read the facts alone, as the shipped one's do)
        cache_size       entries per cache before it is cleared
        adaptive_gain    strength of the uncertainty correction of phi = "adaptive"
        split_uncertainty   opt-in: bonus on the epistemic part (lambda_wm*u_wm), penalty on the
                         rest (lambda_vlm*u_vlm + lambda_pi*u_pi) instead of one u in both terms
        normalize_q      rescale Q (with Eq. 5's uncertainty terms added to it) by the min and
                         max of the Q values backed up in this search (MuZero's MinMaxStats), so
                         the exploration term meets values of order 1: shaped returns differ by a
                         few hundredths between siblings, which c_puct's bonus otherwise drowns.
                         ``virtual_loss`` stays in return units (with batching, scale it down)
        first_play       the value of an unvisited edge: ``"q_init"`` (the constant, as in the
                         paper) or ``"immediate"``: q_init plus the part of its return the
                         expansion already knows, p * r' - (1 - p) * violation_penalty (the world
                         model and the scorer have judged every child by then). Without a prior,
                         a node's first visits otherwise go to its children in index order, an
                         action the model thinks 85% infeasible as soon as one it thinks certain,
                         and the mean backup then drags the node's Q down by the penalties of
                         children a sensible policy would never try (docs/planner.md)
        final_action     which root action a search returns: ``"visits"`` (the most visited, as
                         in the paper and AlphaZero) or ``"secure"``: the visited action with
                         the highest Q + (c_u(phi) - rho(phi)) u - secure_c / sqrt(N), a lower
                         confidence bound on its value that includes Eq. 5's uncertainty term;
                         the adaptive stop then also waits until the most visited action is the
                         secure one. With a confident but wrong prior and tens of simulations
                         the visits follow P, not Q (docs/planner.md)
        secure_c         the width of that bound (>= 0; 0: the highest Q among visited actions)
        shaping_gamma    the discount inside Eq. 1's shaping term, beta * (shaping_gamma *
                         Phi(s') - Phi(s)); None: gamma, Eq. 1 as written. With gamma < 1 the
                         shaping of a path telescopes to gamma^T Phi(s_T) - Phi(s), so the same
                         progress is worth less the deeper a simulation ends, and a root action
                         whose subtree the search has explored deeper is charged more discount
                         than a barely visited sibling (at Phi 0.5, gamma 0.95: 0.07 between
                         depths 4 and 8, several progress steps). 1.0 makes the shaping the
                         discounted sum of progress differences, sum gamma^t (Phi_t+1 - Phi_t),
                         which does not fall with depth (docs/planner.md)
    """

    num_simulations: int = DEFAULT_SIMULATIONS
    horizon: int = 5
    gamma: float = 0.95
    beta: float = 1.0
    alpha: float = 0.1
    lambda_wm: float = 1.0
    lambda_vlm: float = 1.0
    lambda_pi: float = 1.0
    lambda_goal: float = 0.0
    phi: PhiSpec = "node"
    rho_max: float = 1.0
    c_u_max: float = 1.0
    c_puct: float = 1.25
    use_prior: bool = True

    feasibility: str = "expected"
    violation_penalty: float = 0.0
    rollout_policy: str = "uniform"
    terminal_potential: str = "score"
    q_init: float = 0.0
    prune_below: float = 0.0
    max_depth: int = 64
    dirichlet_alpha: float = 0.3
    dirichlet_fraction: float = 0.0

    transpositions: bool = False
    reuse_subtree: bool = False
    adaptive_stop: bool = False
    stop_goal_confidence: float = 0.9
    stop_min_visits: int = 8
    stop_check_every: int = 8
    batch_size: int = 1
    virtual_loss: float = 1.0
    cache: bool = False
    cache_size: int = 200_000
    adaptive_gain: float = 0.5
    split_uncertainty: bool = False
    normalize_q: bool = False
    first_play: str = "q_init"
    final_action: str = "visits"
    secure_c: float = 0.25
    shaping_gamma: float | None = None

    def __post_init__(self) -> None:
        _int(self, "num_simulations", 1)
        _int(self, "horizon", 0)
        _int(self, "max_depth", 1)
        _int(self, "batch_size", 1)
        _int(self, "stop_min_visits", 1)
        _int(self, "stop_check_every", 1)
        _int(self, "cache_size", 1)
        g = _num(self, "gamma")
        if not 0.0 < g <= 1.0:
            raise ConfigError(f"gamma must be in (0, 1], got {g}")
        a = _num(self, "alpha")
        if not 0.0 <= a <= 0.3:
            raise ConfigError(f"alpha (terminal bootstrap) must be in [0, 0.3], got {a}")
        for name in ("beta", "lambda_wm", "lambda_vlm", "lambda_pi", "lambda_goal", "rho_max", "c_u_max",
                     "c_puct", "violation_penalty", "virtual_loss", "adaptive_gain", "secure_c"):
            v = _num(self, name)
            if v < 0:
                raise ConfigError(f"{name} must be >= 0 (it is a weight), got {v}")
        _num(self, "q_init")
        if self.shaping_gamma is not None:
            sg = _num(self, "shaping_gamma")
            if not 0.0 < sg <= 1.0:
                raise ConfigError(f"shaping_gamma must be in (0, 1] or null (= gamma), got {sg}")
        da = _num(self, "dirichlet_alpha")
        if da <= 0:
            raise ConfigError(f"dirichlet_alpha must be > 0, got {da}")
        for name in ("dirichlet_fraction", "stop_goal_confidence", "prune_below"):
            v = _num(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {v}")
        phi = self.phi
        if isinstance(phi, str):
            if phi not in PHI_MODES:
                raise ConfigError(f"phi must be a number in [0, 1] or one of {', '.join(PHI_MODES)}; "
                                  f"got {phi!r}")
        else:
            v = _num(self, "phi")
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"phi must be in [0, 1], got {v}")
        _choice(self, "feasibility", FEASIBILITY_MODES)
        _choice(self, "rollout_policy", ROLLOUT_POLICIES)
        _choice(self, "terminal_potential", TERMINAL_POTENTIALS)
        _choice(self, "first_play", FIRST_PLAY_MODES)
        _choice(self, "final_action", FINAL_ACTION_RULES)
        for name in ("use_prior", "transpositions", "reuse_subtree", "adaptive_stop", "cache",
                     "split_uncertainty", "normalize_q"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")

    # -- conveniences ---------------------------------------------------------------------------
    def replace(self, **changes: Any) -> "PlannerConfig":
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise UnknownNameError("planner config field", sorted(unknown)[0],
                                   [f.name for f in dataclasses.fields(self)])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PlannerConfig":
        """Build from a mapping (YAML / JSON); unknown keys are an error listing the valid ones."""
        names = [f.name for f in dataclasses.fields(cls)]
        for k in data:
            if k not in names:
                raise UnknownNameError("planner config field", k, names)
        return cls(**data)


def _num(cfg: PlannerConfig, name: str) -> float:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number, got {v!r}")
    return float(v)


def _int(cfg: PlannerConfig, name: str, lo: int) -> None:
    v = getattr(cfg, name)
    if isinstance(v, bool) or not hasattr(v, "__index__"):
        raise ConfigError(f"{name} must be an integer, got {v!r}")
    if int(v) < lo:
        hint = " (a budget of 0 simulations cannot choose an action)" \
            if name == "num_simulations" else ""
        raise ConfigError(f"{name} must be >= {lo}{hint}, got {v}")
    object.__setattr__(cfg, name, int(v))


def _choice(cfg: PlannerConfig, name: str, valid: tuple[str, ...]) -> None:
    v = getattr(cfg, name)
    if v not in valid:
        raise UnknownNameError(name, v, valid)


#: Fields added after results were recorded, whose default is exactly the behaviour from before
#: them: at that default they are left out of a run's configuration hash
#: (:func:`hashed_fields`), so a results directory written before the field existed still
#: resumes. A field whose default changes behaviour must not be listed.
HASH_NEUTRAL_DEFAULTS: dict[str, Any] = {"shaping_gamma": None, "lambda_goal": 0.0}


def hashed_fields(fields: dict[str, Any]) -> dict[str, Any]:
    """A planner config's fields (``to_dict()``) without the :data:`HASH_NEUTRAL_DEFAULTS` ones
    at their default: what a run's configuration hash holds of the planner."""
    return {k: v for k, v in fields.items()
            if not (k in HASH_NEUTRAL_DEFAULTS and v == HASH_NEUTRAL_DEFAULTS[k])}


# The four methods of Table I, defined here and nowhere else.
_PAPER = dict(num_simulations=DEFAULT_SIMULATIONS, horizon=5, gamma=0.95, c_puct=1.25)
PRESETS: dict[str, PlannerConfig] = {
    "wm": PlannerConfig(**_PAPER, beta=0.0, alpha=0.0, lambda_wm=1.0, lambda_vlm=0.0,
                        lambda_pi=0.0, phi=0.5, rho_max=1.0, c_u_max=1.0, use_prior=False),
    "wm+vlm": PlannerConfig(**_PAPER, beta=1.0, alpha=0.1, lambda_wm=1.0, lambda_vlm=1.0,
                            lambda_pi=0.0, phi="node", rho_max=1.0, c_u_max=1.0,
                            use_prior=False),
    "wm+llm": PlannerConfig(**_PAPER, beta=0.0, alpha=0.0, lambda_wm=1.0, lambda_vlm=0.0,
                            lambda_pi=1.0, phi=0.5, rho_max=1.0, c_u_max=1.0),
    "full": PlannerConfig(**_PAPER, beta=1.0, alpha=0.1, lambda_wm=1.0, lambda_vlm=1.0,
                          lambda_pi=1.0, phi="node", rho_max=1.0, c_u_max=1.0),
}

#: Named profiles: settings laid over a method's preset, the same for every method, so that the
#: methods still differ exactly where the paper's ablations differ.
#:
#: ``paper``: nothing over the presets (Algorithm 1 and Eqs. 4-5 as written).
#:
#: ``agent`` (what the agent and every shipped table use): the same search machinery and
#: stopping rule for all methods, so that "simulations per successful episode" compares like
#: with like:
#: - prune_below: an action the world model believes infeasible (p_success < 0.1) is not expanded;
#:   51 type-legal actions of which ~10 are feasible at any state would otherwise take most of a
#:   64-simulation budget just to try each once;
#: - rollout_policy "feasible", horizon 3: rollouts pick uniformly among the actions the world
#:   model believes feasible (a uniform rollout over all 51 actions hits an infeasible one 4 times
#:   in 5, and its penalty drowns every other signal);
#: - violation_penalty: an imagined infeasible action costs this much (weighted by 1 - p_success);
#: - reuse_subtree: keep the tree when the observed state is the imagined child;
#: - adaptive_stop: stop a decision when its best action can no longer be overtaken;
#: - cache: prior and scorer calls, and every action imagined from a state, are memoised by state
#:   (a wm episode of T1 expands 292 distinct states 2,815 times: 5x less planning time);
#: - c_u_max = rho_max = 0.1: Eq. 5's uncertainty terms do not shrink with visits, so at scale 1
#:   an uncertain action (u_wm about 0.2 where the model doubts an action) out-scores every
#:   difference of Q (progress steps of about 0.03), takes the visits and is executed: with the
#:   scorer's Phi that made 11% of wm+vlm's primitives violations in the symbolic world, 1.6% at
#:   0.1 (docs/agent.md). Equal scales keep the paper's balance point at phi = 0.5, where the
#:   fixed-phi methods (wm, wm+llm) sit, so for them nothing changes;
#: - first_play "immediate": an unvisited edge is valued by what its expansion already knows,
#:   p * r' - (1 - p) * violation_penalty, not 0. Without a prior a node's first visits went to
#:   its children in index order (an imagined pickup from a closed cabinet at p = 0.15 as soon
#:   as open(cabinet)), and their penalties, averaged into the node's Q, made the right
#:   navigation the worst-valued one at T1's root. Symbolic Table I (10 seeds): wm+vlm 0% -> 8%,
#:   full 120 -> 101 simulations per success and 1.0% -> 0.2% violations, wm+llm 110 -> 104 and
#:   0.4% -> 0%, wm unchanged at 0% (docs/agent.md).
PROFILES: dict[str, dict[str, Any]] = {
    "paper": {},
    "agent": dict(prune_below=0.1, rollout_policy="feasible", horizon=3, violation_penalty=0.5,
                  reuse_subtree=True, adaptive_stop=True, cache=True, c_u_max=0.1, rho_max=0.1,
                  first_play="immediate"),
}


def preset(name: str, profile: str = "paper", **overrides: Any) -> PlannerConfig:
    """The config of a Table I method (``wm``, ``wm+vlm``, ``wm+llm``, ``full``) under a named
    profile (:data:`PROFILES`: ``paper``, the default, or ``agent``), with overrides on top."""
    try:
        cfg = PRESETS[name]
    except (KeyError, TypeError):
        raise UnknownNameError("planner preset", name, PRESETS) from None
    try:
        laid = PROFILES[profile]
    except (KeyError, TypeError):
        raise UnknownNameError("planner profile", profile, PROFILES) from None
    changes = {**laid, **overrides}
    return cfg.replace(**changes) if changes else cfg


__all__ = ["PlannerConfig", "PRESETS", "PROFILES", "DEFAULT_SIMULATIONS", "preset", "HASH_NEUTRAL_DEFAULTS", "hashed_fields",
           "PHI_MODES", "FEASIBILITY_MODES", "ROLLOUT_POLICIES", "TERMINAL_POTENTIALS",
           "FIRST_PLAY_MODES", "FINAL_ACTION_RULES"]
