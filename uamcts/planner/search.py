"""Algorithm 1: uncertainty-aware MCTS with the hybrid UCB (Eq. 5), shaped rollouts (Eqs. 1-2)
and the combined uncertainty (Eq. 4), plus the switchable extensions of :class:`PlannerConfig`.

This module is the driver: :class:`Planner` (state across real steps), the root (fresh, or a
reused subtree; root noise) and one loop of simulations built from plain functions chosen by
the config once per search. One simulation:

1. *Selection* (:func:`uamcts.planner.selection.simulate` with the rule of
   :func:`~uamcts.planner.selection.action_selection`): from the root by Eq. 5 until an edge
   leads to a node that is not expanded yet (or is terminal, or closes a cycle with
   transpositions, or lies at ``max_depth``).
2. *Leaf evaluation* (:func:`uamcts.planner.leaf_evaluation.evaluate_new` and
   :func:`~uamcts.planner.leaf_evaluation.leaf_value`): expansion of the new leaves
   (:class:`uamcts.planner.expansion.Expansion`: the prior, one ``world_model.step`` of every
   legal action, the scorer, the task; per edge r' of Eq. 1 and u of Eq. 4), then a rollout of horizon H in the world model with the return G of Eq. 2
   (:func:`uamcts.planner.leaf_evaluation.rollout`, p_success-weighted).
3. *Backup* (:func:`uamcts.planner.backup.backward`) along the path:
   ``g <- p * (r' + gamma * g) - (1 - p) * violation_penalty``; N(s, a) += 1, W(s, a) += g,
   Q = W / N, N(s) += 1.
4. *Stopping* (:func:`uamcts.planner.stopping.stopping_rule`, with ``adaptive_stop``).

With ``batch_size`` K > 1 each round runs K descents (virtual loss spreads them), evaluates their
leaves together and backs each up. The root is expanded before the first simulation (its
expansion is its first visit, so that sqrt(N(s)) >= 1 at every selection). The returned action
is chosen by :func:`uamcts.planner.selection.final_action` (default: the highest root visit
count, ties: lowest index), with the visit distribution, Q, u and the number of simulations used.
"""

from __future__ import annotations

import gc
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable

import numpy as np

from uamcts.errors import ConfigError
from uamcts.planner.config import PlannerConfig
from uamcts.planner.backup import backward
from uamcts.planner.leaf_evaluation import evaluate_new, leaf_value, rollout
from uamcts.planner.expansion import Expansion, renormalised
from uamcts.planner.imagination import Imagination, SearchCaches
from uamcts.planner.protocols import NullTask, ProtocolError, default_state_key
from uamcts.planner.selection import (action_selection, final_action, most_visited,
                                      secure_action, simulate)
from uamcts.planner.stopping import leaders_agree, stopping_rule
from uamcts.planner.tree import TERM_END, TERM_NONE, Tree

_NEG_INF = float("-inf")


@dataclass
class RootRecord:
    """What the search saw at its root, for the caller's record of the step (no model is asked
    again after the search): every action imagined from the root once (``next_states``,
    ``p_success``, ``u_wm``: the world model's own answers, before any mask), the root's Phi and
    u_vlm (None when the search used no scorer) and the prior's P(a | root) and u_pi as the
    prior gave them, before masks and noise (None when it used no prior)."""

    next_states: list
    p_success: np.ndarray
    u_wm: np.ndarray
    phi: float | None
    u_vlm: float | None
    prior: np.ndarray | None
    u_pi: float | None


@dataclass
class SearchResult:
    """What one search returns. Arrays are over the A actions of the root."""

    action: int
    visits: np.ndarray            # N(root, a)
    q: np.ndarray                 # Q(root, a); NaN where unvisited
    u: np.ndarray                 # u(root, a) of Eq. 4
    prior: np.ndarray             # P(a | root) as used (after root noise)
    value: float                  # the root's mean backed-up return
    simulations_used: int         # simulations run by this call (reused visits not included)
    stop_reason: str              # "budget", "decided" (cannot be overtaken), "goal", "reused"
    tree: Tree
    stats: dict[str, int] = field(default_factory=dict)
    root: RootRecord | None = None  # with ``record_root``: what the search saw at its root

    def policy(self, temperature: float = 1.0) -> np.ndarray:
        """Visit distribution N^(1/T) / sum (T -> 0: one-hot on the chosen action)."""
        n = self.visits.astype(np.float64)
        if temperature <= 0:
            out = np.zeros_like(n)
            out[self.action] = 1.0
            return out
        n = n ** (1.0 / temperature)
        s = n.sum()
        return n / s if s > 0 else np.full_like(n, 1.0 / n.size)

    def sample_action(self, rng: np.random.Generator, temperature: float = 1.0) -> int:
        return int(rng.choice(self.visits.size, p=self.policy(temperature)))

    def principal_variation(self, max_len: int = 64) -> list[int]:
        """The most visited line of actions from the root."""
        t, node, out = self.tree, self.tree.root, []
        seen = set()
        while len(out) < max_len and t.edges[node] is not None and node not in seen:
            seen.add(node)
            e = t.edges[node]
            a = e.n.index(max(e.n))
            if e.n[a] == 0:
                break
            out.append(a)
            c = e.child[a]
            if c < 0 or e.term[a]:
                break
            node = c
        return out


class Planner:
    """Holds a config, and (for subtree reuse and caching) state across real steps.

    ``state_key``: hashable identity of a state for transpositions, reuse and caching (default
    :func:`uamcts.planner.protocols.default_state_key`: ``state.key`` or the state itself).
    Call :meth:`reset` when the task changes; the planner also resets itself when it is given
    other model objects than in the previous search.
    """

    def __init__(self, config: PlannerConfig | None = None, *,
                 state_key: Callable[[Any], Hashable] | None = None):
        if config is None:
            config = PlannerConfig()
        if not isinstance(config, PlannerConfig):
            raise ConfigError(f"config must be a PlannerConfig, got {type(config).__name__}")
        self.config = config
        self.state_key = state_key or default_state_key
        self.reset()

    def reset(self) -> None:
        """Forget the previous tree and the caches."""
        self._tree: Tree | None = None
        self._models: tuple | None = None
        self._caches = SearchCaches.sized(self.config.cache_size)

    # ------------------------------------------------------------------------------------------
    def search(self, root: Any, world_model: Any, scorer: Any = None, prior: Any = None, *,
               task: Any = None, rng: np.random.Generator | int | None = None,
               legal: Sequence[bool] | np.ndarray | None = None,
               num_simulations: int | None = None,
               root_mask: Callable[[np.ndarray, list], np.ndarray] | None = None,
               record_root: bool = False) -> SearchResult:
        """Plan from ``root`` and return the chosen action with the search statistics.

        world_model  implements ``WorldModel`` (``num_actions`` and batched ``step``)
        scorer       ``ProgressScorer`` or None (Phi = 0, u_vlm = 0; then no shaping signal)
        prior        ``Prior`` or None (uniform, u_pi = 0); ignored when ``config.use_prior`` is
                     False
        task         ``TaskModel`` (reward, is_terminal); default: the world model if it has
                     ``reward`` and ``is_terminal``, else reward 0 and no terminal states
        rng          a seeded ``numpy.random.Generator`` (or an int seed; None means seed 0):
                     same seed, same tree
        legal        optional bool[A] mask of the root's actions (the task's ``legal_mask``, if
                     any, applies at every node)
        num_simulations  overrides ``config.num_simulations`` for this call
        root_mask    optional ``root_mask(legal, imagined_next) -> bool[A]``: narrows the root's
                     legal actions from every action imagined once from the root (the agent's
                     no-op and revisit masks); it must leave at least one action legal
        record_root  return what the search saw at its root (:class:`RootRecord`) in
                     ``result.root``: every action imagined, Phi and the prior of the root
        """
        cfg = self.config
        A = getattr(world_model, "num_actions", None)
        if A is None or isinstance(A, bool) or not hasattr(A, "__index__") or int(A) < 1:
            raise ProtocolError("the world model must have an integer num_actions >= 1, got "
                                f"{A!r}")
        A = int(A)
        budget = cfg.num_simulations if num_simulations is None else num_simulations
        if isinstance(budget, bool) or not hasattr(budget, "__index__") or int(budget) < 1:
            raise ConfigError(f"num_simulations must be an integer >= 1 (a budget of 0 cannot "
                              f"choose an action), got {budget!r}")
        budget = int(budget)
        if rng is None:
            rng = np.random.default_rng(0)
        elif not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(rng)
        if task is None:
            task = world_model if (hasattr(world_model, "reward")
                                   and hasattr(world_model, "is_terminal")) else NullTask()
        use_prior = cfg.use_prior and prior is not None
        if not cfg.use_prior:
            prior = None
        if legal is not None:
            legal = np.asarray(legal, dtype=bool).reshape(-1)
            if legal.shape != (A,):
                raise ProtocolError(f"legal mask has {legal.size} entries for {A} actions")
            if not legal.any():
                raise ProtocolError("legal mask excludes every action")
        models = (id(world_model), id(scorer), id(prior), id(task), A)
        if self._models != models:
            self.reset()
            self._models = models
        # The tree is millions of small lists; the cyclic garbage collector would rescan them
        # again and again while they grow (it cost half the time). Nothing here makes cycles.
        gc_was_enabled = gc.isenabled()
        gc.disable()
        try:
            return _Search(self, cfg, A, budget, world_model, scorer, prior, use_prior, task,
                           rng, legal, root, root_mask, record_root).run()
        finally:
            if gc_was_enabled:
                gc.enable()


def search(root: Any, world_model: Any, scorer: Any = None, prior: Any = None, *,
           config: PlannerConfig | None = None, **kwargs: Any) -> SearchResult:
    """One-shot functional form: ``Planner(config).search(root, world_model, ...)``."""
    return Planner(config).search(root, world_model, scorer, prior, **kwargs)


class _Search:
    """One call of :meth:`Planner.search`: the models, the expansion and the rules chosen by the
    config, and the loop of simulations built from them (:meth:`loop`)."""

    def __init__(self, planner, cfg, A, budget, wm, scorer, prior, use_prior, task, rng, legal,
                 root, root_mask=None, record_root=False):
        self.p, self.cfg, self.A, self.budget = planner, cfg, A, budget
        self.use_prior, self.task, self.rng, self.legal = use_prior, task, rng, legal
        self.root_state = root
        self.key = planner.state_key
        need_phi = (cfg.beta != 0.0 or cfg.alpha != 0.0 or cfg.lambda_vlm != 0.0
                    or isinstance(cfg.phi, str))
        self.use_scorer = scorer is not None and need_phi
        self.legal_mask = getattr(task, "legal_mask", None)
        self.use_keys = cfg.transpositions or cfg.reuse_subtree
        self.stats = dict(wm_calls=0, wm_transitions=0, scorer_calls=0, scorer_states=0,
                          prior_calls=0, cache_hits=0, expansions=0, rollout_steps=0)
        self.im = Imagination(A, wm, scorer, prior, task, use_prior=use_prior,
                              use_scorer=self.use_scorer, key=self.key,
                              caches=planner._caches if cfg.cache else None,
                              feasible_threshold=max(cfg.prune_below, 0.5), stats=self.stats)
        self.root_row = None
        if root_mask is not None or record_root:
            # every action from the root, once (memoised like any state's): the caller's masks
            # and its record of the step read this, so nothing is imagined twice per decision
            self.root_row = self.im.imagine_all(root)
        if root_mask is not None:
            base = np.ones(A, dtype=bool) if legal is None else legal
            legal = np.asarray(root_mask(base.copy(), self.root_row[0]), dtype=bool).reshape(-1)
            if legal.shape != (A,) or not legal.any():
                raise ProtocolError("root_mask must return a bool[A] mask with an action legal")
            self.legal = legal
        self.record_root = record_root
        # the task's own uncertainty (u_goal), the same for every edge of this search
        u_task = (cfg.lambda_goal * float(getattr(task, "uncertainty", 0.0) or 0.0)
                  if cfg.lambda_goal else 0.0)
        self.expansion = Expansion(cfg, A, self.im, use_scorer=self.use_scorer, legal=legal,
                                   legal_mask=self.legal_mask, u_task=u_task, stats=self.stats)
        self.q_bounds = [float("inf"), _NEG_INF]  # normalize_q: min and max backed-up Q

    # -- the root ---------------------------------------------------------------------------------
    def new_root(self) -> Tree:
        t = Tree(self.A)
        s = self.root_state
        phi, uv = self.im.score([s])
        key = self.key(s) if self.use_keys else None
        term = self.task.is_terminal([s])
        term = bool(list(term.tolist() if type(term) is np.ndarray else term)[0])
        n = t.add_node(s, -1, -1, 0, phi[0], uv[0], TERM_END if term else TERM_NONE, key)
        t.root = n
        return t

    def find_reused_root(self) -> Tree | None:
        old = self.p._tree
        if old is None or not self.cfg.reuse_subtree:
            return None
        masked = self.legal is not None and not bool(np.all(self.legal))
        if masked and self.cfg.transpositions:
            return None  # a DAG's root edges are shared with other parents: search afresh
        key = self.key(self.root_state)
        if self.cfg.transpositions:
            n = old.table.get(key)
        else:
            n = None
            for _, c in old.children(old.root):
                if old.key[c] == key:
                    n = c
                    break
        if n is None or old.edges[n] is None:
            return None
        if masked and not _mask_reused_root(old, n, self.legal, self.cfg.c_puct):
            return None
        r = old.edges[old.root]  # undo root noise on the old root
        r.cpp = [self.cfg.c_puct * p for p in r.prior]
        r.x = [v / (1 + c) for v, c in zip(r.cpp, r.n)]
        old.root = n
        return old

    def run(self) -> SearchResult:
        cfg, A = self.cfg, self.A
        t = self.find_reused_root()
        reused = t is not None
        if t is None:
            t = self.new_root()
        root = t.root
        if t.terminal[root] == TERM_NONE and t.edges[root] is None:
            self.expansion.expand(t, [root])
            t.visits[root] += 1
        if t.edges[root] is None:
            raise ProtocolError("the root state is terminal: there is nothing to plan")
        e = t.edges[root]
        if cfg.dirichlet_fraction > 0.0:
            f = cfg.dirichlet_fraction
            idx = [a for a in range(A) if e.legal is None or e.legal[a]]
            noise = self.rng.dirichlet([cfg.dirichlet_alpha] * len(idx)).tolist()
            P = list(e.prior)
            for j, a in enumerate(idx):
                P[a] = (1 - f) * P[a] + f * noise[j]
            e.cpp = [cfg.c_puct * p for p in P]
            e.x = [v / (1 + c) for v, c in zip(e.cpp, e.n)]
        else:
            P = e.prior
        budget = self.budget
        if reused:
            budget = max(0, budget - sum(e.n))
        if cfg.normalize_q and reused:
            self.q_bounds = list(_visited_q_bounds(t))
        used, reason = self.loop(t, budget)
        if reused and used == 0:
            reason = "reused"
        self.p._tree = t if cfg.reuse_subtree else None
        n = np.asarray(e.n, dtype=np.int64)
        best = final_action(e, cfg.final_action, cfg.secure_c)
        return SearchResult(
            action=int(best), visits=n, q=t.q(root), u=np.asarray(e.u, dtype=np.float64),
            prior=np.asarray(P, dtype=np.float64), value=t.value(root),
            simulations_used=used, stop_reason=reason, tree=t, stats=dict(self.stats),
            root=self.root_record() if self.record_root else None)

    def root_record(self) -> RootRecord:
        """The root's row, Phi and prior, read from the search's memo tables (a model is asked
        only where the search never asked it: with ``cache`` off)."""
        s = self.root_state
        ns, ps, uw = self.root_row[0], self.root_row[1], self.root_row[2]
        phi = u_vlm = None
        if self.use_scorer:
            ph, uv = self.im.score([s])
            phi, u_vlm = float(ph[0]), float(uv[0])
        probs = u_pi = None
        if self.use_prior:
            P, up = self.im.priors([s])[0]
            probs, u_pi = np.asarray(P, dtype=np.float64), float(up)
        return RootRecord(next_states=list(ns), p_success=np.asarray(ps, dtype=np.float64),
                          u_wm=np.asarray(uw, dtype=np.float64), phi=phi, u_vlm=u_vlm,
                          prior=probs, u_pi=u_pi)

    # -- the loop of simulations ------------------------------------------------------------------
    def loop(self, t: Tree, budget: int) -> tuple[int, str]:
        """Batches of ``batch_size`` simulations until the budget is spent or the stopping rule
        ends the search: ``simulate`` (the descents), ``evaluate_new`` (their new leaves), then per
        descent its leaf's value (``evaluate_new``'s, else ``leaf_value``) and ``backward`` (the
        backup), then ``stop``. Returns (simulations run, stop reason)."""
        cfg = self.cfg
        K = cfg.batch_size
        trans = cfg.transpositions
        adaptive = self.expansion.phi_mode == "adaptive"
        # one leaf at a time in a tree with a fixed or node phi: a node's expansion is one
        # memoised look at every action of its state, and an unexpanded leaf at the depth limit
        # is valued by its bootstrap (the batched form takes the mean of its earlier values)
        one_by_one = K == 1 and not trans and not adaptive
        self.expansion.memo = one_by_one and self.legal_mask is None
        expand = self.expansion.expand
        vl = cfg.virtual_loss if K > 1 else 0.0
        gamma, pen, qi, alpha = cfg.gamma, cfg.violation_penalty, cfg.q_init, cfg.alpha
        max_depth = t.depth[t.root] + cfg.max_depth  # depth is counted from the first root
        ignore_p = cfg.feasibility == "ignore"
        keyf = self.key if self.use_keys else None
        select = action_selection(cfg.normalize_q)
        bounds = self.q_bounds
        backup_bounds = bounds if cfg.normalize_q else None
        refresh = self.expansion.refresh if adaptive else None
        rollout_fn = partial(rollout, self.im, cfg, self.rng, self.stats, self.use_scorer,
                             self.use_prior, self.expansion.shaping_gamma) if cfg.horizon else None
        stop = stopping_rule(cfg.adaptive_stop, check_every=cfg.stop_check_every,
                             goal_confidence=cfg.stop_goal_confidence,
                             min_visits=cfg.stop_min_visits,
                             secure_c=cfg.secure_c if cfg.final_action == "secure" else None)
        used = 0
        reason = "budget"
        while used < budget:
            k = K if budget - used >= K else budget - used
            if k == 1:
                descents = (simulate(t, max_depth, select, bounds, keyf, trans, vl, refresh),)
            else:
                descents = [simulate(t, max_depth, select, bounds, keyf, trans, vl, refresh)
                            for _ in range(k)]
            new = evaluate_new(t, descents, max_depth, expand, rollout_fn, alpha)
            for path, leaf, cyc in descents:
                g = new.get(leaf) if new else None
                if g is None:
                    g = leaf_value(t, leaf, cyc, alpha, qi, one_by_one)
                backward(t, path, leaf, cyc, g, gamma, pen, ignore_p, vl, backup_bounds)
            used += k
            if stop is not None:
                why = stop(t, used, k, budget)
                if why is not None:
                    reason = why
                    break
        return used, reason


def _mask_reused_root(t: Tree, n: int, legal, c_puct: float) -> bool:
    """Apply a root mask to a reused node ``n`` as a fresh root would have it: the masked actions
    become illegal and forget their visits (the node's N and value sum lose them too), and the
    prior is renormalised over what stays legal. False (nothing changed) when no action would
    stay legal: the caller then searches afresh."""
    e = t.edges[n]
    A = len(e.n)
    old = e.legal
    keep = [bool(legal[a]) and (old is None or old[a]) for a in range(A)]
    if not any(keep):
        return False
    if keep == (old if old is not None else [True] * A):
        return True
    for a in range(A):
        if not keep[a] and e.n[a]:
            t.visits[n] -= e.n[a]
            t.value_sum[n] -= e.w[a]
            e.n[a], e.w[a] = 0, 0.0
    e.prior = renormalised(e.prior, keep)
    e.cpp = [c_puct * p for p in e.prior]
    e.x = [v / (1 + m) for v, m in zip(e.cpp, e.n)]
    e.legal = keep
    e.u = [u if k else 0.0 for u, k in zip(e.u, keep)]
    e.qb = [q if k else _NEG_INF for q, k in zip(e.qb, keep)]
    return True


# the names the tests and older callers import from here
_secure_action = secure_action
_most_visited = most_visited
_leaders_agree = leaders_agree


def _visited_q_bounds(t: Tree) -> tuple[float, float]:
    """(min, max) of Q + bias over the visited edges of a (reused) tree."""
    lo, hi = float("inf"), _NEG_INF
    for e in t.edges:
        if e is None:
            continue
        for qb, n in zip(e.qb, e.n):
            if n > 0:
                lo, hi = min(lo, qb), max(hi, qb)
    return lo, hi


__all__ = ["Planner", "RootRecord", "SearchResult", "search"]
