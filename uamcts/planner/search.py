"""Algorithm 1: uncertainty-aware MCTS with the hybrid UCB (Eq. 5), shaped rollouts (Eqs. 1-2)
and the combined uncertainty (Eq. 4), plus the switchable extensions of :class:`PlannerConfig`.

One simulation:

1. *Selection* from the root by Eq. 5 until an edge leads to a node that is not expanded yet
   (or is terminal, or closes a cycle with transpositions, or lies at ``max_depth``).
2. *Expansion* of that node with all its actions in one batched call each: the prior P(a|s) and
   u_pi(s); ``world_model.step`` on (s, a) for every legal a -> s'_a, p_success, u_wm; the
   scorer on every s'_a -> Phi(s'_a), u_vlm; the task's reward and termination. Per edge the
   shaped reward r' (Eq. 1) and u(s, a) (Eq. 4) are cached.
3. *Rollout* of horizon H from the new node in the world model, with the return G of Eq. 2
   (p_success-weighted, see :mod:`uamcts.planner.shaping`).
4. *Backup* along the path: ``g <- p * (r' + gamma * g) - (1 - p) * violation_penalty``;
   N(s, a) += 1, W(s, a) += g, Q = W / N, N(s) += 1.

The root is expanded before the first simulation (its expansion is its first visit, so that
sqrt(N(s)) >= 1 at every selection). The returned action has the highest root visit count (ties:
lowest index), with the visit distribution, Q, u and the number of simulations used.
"""

from __future__ import annotations

import gc
import math
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from uamcts.errors import ConfigError
from uamcts.planner.config import PlannerConfig
from uamcts.planner.imagination import Imagination, SearchCaches
from uamcts.planner.protocols import NullTask, ProtocolError, default_state_key
from uamcts.planner.tree import TERM_END, TERM_GOAL, TERM_NONE, Edges, Tree
from uamcts.planner.ucb import adaptive_phi

_NEG_INF = float("-inf")
#: normalize_q: below this spread of backed-up Q values the raw values are used (nothing to
#: rescale yet: one value, or siblings that all agree)
_Q_SPAN_MIN = 1e-6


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
               num_simulations: int | None = None) -> SearchResult:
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
                           rng, legal, root).run()
        finally:
            if gc_was_enabled:
                gc.enable()


def search(root: Any, world_model: Any, scorer: Any = None, prior: Any = None, *,
           config: PlannerConfig | None = None, **kwargs: Any) -> SearchResult:
    """One-shot functional form: ``Planner(config).search(root, world_model, ...)``."""
    return Planner(config).search(root, world_model, scorer, prior, **kwargs)


class _Search:
    """One call of :meth:`Planner.search`; the hot loop keeps everything in locals."""

    def __init__(self, planner, cfg, A, budget, wm, scorer, prior, use_prior, task, rng, legal,
                 root):
        self.p, self.cfg, self.A, self.budget = planner, cfg, A, budget
        self.wm, self.scorer, self.prior, self.use_prior = wm, scorer, prior, use_prior
        self.task, self.rng, self.legal, self.root_state = task, rng, legal, root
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
        self.uniform = self.im.uniform  # the same list: expansions tell a uniform prior by identity
        self.arange = self.im.arange
        self.uniform_x = [cfg.c_puct / A] * A
        self.zeros_float = [0.0] * A  # shared, never written
        self.beta, self.gamma, self.cp, self.q_init = cfg.beta, cfg.gamma, cfg.c_puct, cfg.q_init
        # Eq. 1's discount inside the shaping term (docs/planner.md, "shaping_gamma")
        self.shaping_gamma = cfg.gamma if cfg.shaping_gamma is None else cfg.shaping_gamma
        self.lw, self.lv, self.lp = cfg.lambda_wm, cfg.lambda_vlm, cfg.lambda_pi
        # the task's own uncertainty (u_goal), the same for every edge of this search
        self.u_task = (cfg.lambda_goal * float(getattr(task, "uncertainty", 0.0) or 0.0)
                       if cfg.lambda_goal else 0.0)
        self.c_u_max, self.rho_max = cfg.c_u_max, cfg.rho_max
        self.zero_term = cfg.terminal_potential == "zero"
        self.u_sum = 0.0
        self.u_count = 0
        self.split = cfg.split_uncertainty
        self.first_play = cfg.first_play == "immediate"
        self.q_bounds = (float("inf"), _NEG_INF)  # normalize_q: min and max backed-up Q
        if isinstance(cfg.phi, str):
            self.phi_mode = cfg.phi
            self.phi_fixed = 0.0
        else:
            self.phi_mode = "fixed"
            self.phi_fixed = float(cfg.phi)

    # -- the phi of Eq. 5 at a node and the row that depends on it ------------------------------
    def node_phi(self, t: Tree, n: int) -> float:
        if self.phi_mode == "fixed":
            return self.phi_fixed
        if self.phi_mode == "node":
            return t.phi[n]
        um = self.u_sum / self.u_count if self.u_count else 0.0
        return adaptive_phi(t.phi[n], t.u_node[n], um, self.cfg.adaptive_gain)

    def set_bias(self, t: Tree, n: int, phi: float) -> None:
        cfg = self.cfg
        e = t.edges[n]
        t.phi_used[n] = phi
        cu = cfg.c_u_max * (1.0 - phi)
        rh = cfg.rho_max * phi
        if self.split:
            bias = [cu * x - rh * (u - x) for x, u in zip(e.uwm, e.u)]
        else:
            k = cu - rh
            bias = [k * u for u in e.u] if k != 0.0 else [0.0] * self.A
        e.bias = bias
        if e.q0 is not None:
            qb = [(w / c if c else q0) + b for w, c, b, q0 in zip(e.w, e.n, bias, e.q0)]
        else:
            qi = cfg.q_init
            qb = [(w / c if c else qi) + b for w, c, b in zip(e.w, e.n, bias)]
        if e.legal is not None:
            for a, ok in enumerate(e.legal):
                if not ok:
                    qb[a] = _NEG_INF
        e.qb = qb

    # -- expansion of one node, the common case: no masks, one node (same result as expand) ------
    def expand1(self, t: Tree, n: int) -> None:
        s = t.state[n]
        if self.use_prior:
            P, upi = self.im.priors([s])[0]
        else:
            P, upi = self.uniform, 0.0
        A = self.A
        ns, ps, uw, rs, codes = self.im.imagine_all(s)
        self.stats["expansions"] += 1
        thr = self.cfg.prune_below
        legal_row = None
        if thr > 0.0:
            keep = [p >= thr for p in ps]
            if any(keep) and not all(keep):
                legal_row = keep
                P = _renormalised(P, keep)
        if self.use_scorer:
            phs, uvs = self.im.score(ns)
            beta, sg = self.beta, self.shaping_gamma
            if beta != 0.0:
                ph = t.phi[n]
                if self.zero_term:
                    rs_ = [r + beta * (sg * (0.0 if tc else f) - ph)
                           for r, f, tc in zip(rs, phs, codes)]
                else:
                    rs_ = [r + beta * (sg * f - ph) for r, f in zip(rs, phs)]
            else:
                rs_ = rs
        else:
            phs = uvs = self.zeros_float
            rs_ = rs
        lw, lv = self.lw, self.lv
        pu = self.lp * upi + self.u_task
        if lv != 0.0 and self.use_scorer:
            e_u = [lw * x + lv * y + pu for x, y in zip(uw, uvs)]
        elif pu:
            e_u = [lw * x + pu for x in uw]
        elif lw != 0.0:
            e_u = [lw * x for x in uw]
        else:
            e_u = self.zeros_float
        if legal_row is not None:
            e_u = [u if ok else 0.0 for u, ok in zip(e_u, legal_row)]
        cpp = self.uniform_x if P is self.uniform else [self.cp * v for v in P]
        e = Edges(ns, ps, [lw * v for v in uw] if self.split else e_u, phs, uvs, rs, rs_, codes,
                  e_u, legal_row, P, cpp)
        t.edges[n] = e
        t.u_pi[n] = upi
        if self.first_play:
            e.q0 = self.first_play_values(e)
        if legal_row is not None:
            phi = self.phi_fixed if self.phi_mode == "fixed" else self.node_phi(t, n)
            self.set_bias(t, n, phi)
            return
        if self.phi_mode == "fixed":
            phi = self.phi_fixed
        elif self.phi_mode == "node":
            phi = t.phi[n]
        else:
            su = sum(e_u)
            t.u_node[n] = su / A
            self.u_sum += su
            self.u_count += A
            phi = self.node_phi(t, n)
        if self.split or e.q0 is not None:
            self.set_bias(t, n, phi)
            return
        t.phi_used[n] = phi
        k = self.c_u_max * (1.0 - phi) - self.rho_max * phi
        if k != 0.0 and e_u is not self.zeros_float:
            e.bias = b = [k * u for u in e_u]
            qi = self.q_init
            e.qb = b[:] if qi == 0.0 else [qi + v for v in b]
        else:
            e.bias = self.zeros_float
            e.qb = [self.q_init] * A

    # -- expansion of a batch of nodes -----------------------------------------------------------
    def expand(self, t: Tree, nodes: list[int]) -> None:
        cfg, A = self.cfg, self.A
        states = [t.state[n] for n in nodes]
        nb = len(nodes)
        pri = self.im.priors(states)
        masks = None
        if self.legal_mask is not None:
            m = np.asarray(self.legal_mask(states), dtype=bool)
            if m.shape != (nb, A):
                raise ProtocolError(f"task.legal_mask returned shape {m.shape}, expected "
                                    f"({nb}, {A})")
            masks = m.copy()
        if self.legal is not None and t.root in nodes:
            if masks is None:
                masks = np.ones((nb, A), dtype=bool)
            masks[nodes.index(t.root)] &= self.legal
        if masks is not None:
            for i in range(nb):
                if not masks[i].any():
                    masks[i] = True  # nothing legal: let the world model judge every action
            if masks.all():
                masks = None
        if masks is not None:
            sb = [s for i, s in enumerate(states) for a in range(A) if masks[i, a]]
            ab = np.nonzero(masks)[1].astype(np.int64)
            counts = masks.sum(axis=1).tolist()
        else:
            sb = states * A if nb == 1 else [s for s in states for _ in range(A)]
            ab = self.arange if nb == 1 else np.tile(self.arange, nb)
            counts = None
        ns, ps, uw = self.im.step(sb, ab)
        phs, uvs = self.im.score(ns)
        rs, codes = self.im.outcomes(sb, ab, ns)
        beta, sg = cfg.beta, self.shaping_gamma
        lw, lv, lp = cfg.lambda_wm, cfg.lambda_vlm, cfg.lambda_pi
        u_task = self.u_task
        zero_term = cfg.terminal_potential == "zero"
        qi, cp = cfg.q_init, cfg.c_puct
        fixed = self.phi_mode == "fixed"
        split = self.split
        use_scorer = self.use_scorer
        prune = cfg.prune_below
        self.stats["expansions"] += nb
        off = 0
        for i, n in enumerate(nodes):
            P, upi = pri[i]
            if masks is not None and counts[i] < A:
                c = counts[i]
                mk = masks[i].tolist()
                idx = [a for a in range(A) if mk[a]]
                P = _renormalised(P, mk)
                e_state, e_p, e_uw, e_phi, e_uv, e_rw, e_tc = _expand_rows(
                    idx, A, ns[off:off + c], ps[off:off + c], uw[off:off + c],
                    phs[off:off + c], uvs[off:off + c], rs[off:off + c], codes[off:off + c])
                legal_row = mk
            else:
                c = A
                if nb == 1:
                    e_state, e_p, e_uw, e_phi, e_uv, e_rw, e_tc = ns, ps, uw, phs, uvs, rs, codes
                else:
                    sl = slice(off, off + A)
                    e_state, e_p, e_uw, e_phi, e_uv, e_rw, e_tc = (
                        ns[sl], ps[sl], uw[sl], phs[sl], uvs[sl], rs[sl], codes[sl])
                legal_row = None
            off += c
            if prune > 0.0:
                base = legal_row if legal_row is not None else [True] * A
                keep = [ok and p >= prune for ok, p in zip(base, e_p)]
                if any(keep) and keep != base:
                    P = _renormalised(P, keep)
                    legal_row = keep
            if beta != 0.0 and use_scorer:
                ph = t.phi[n]
                if zero_term:
                    e_r = [r + beta * (sg * (0.0 if tc else f) - ph)
                           for r, f, tc in zip(e_rw, e_phi, e_tc)]
                else:
                    e_r = [r + beta * (sg * f - ph) for r, f in zip(e_rw, e_phi)]
            else:
                e_r = e_rw
            pu = lp * upi + u_task
            if lv != 0.0 and use_scorer:
                e_u = [lw * x + lv * y + pu for x, y in zip(e_uw, e_uv)]
            elif lw != 0.0:
                e_u = [lw * x + pu for x in e_uw] if pu else [lw * x for x in e_uw]
            else:
                e_u = [pu] * A
            if legal_row is not None:
                e_u = [u if ok else 0.0 for u, ok in zip(e_u, legal_row)]
            e_uwm = [lw * x for x in e_uw] if self.split else e_u
            cpp = self.uniform_x if P is self.uniform else [cp * v for v in P]
            e = Edges(e_state, e_p, e_uwm, e_phi, e_uv, e_rw, e_r, e_tc, e_u, legal_row, P, cpp)
            t.edges[n] = e
            t.u_pi[n] = upi
            if self.first_play:
                e.q0 = self.first_play_values(e)
            su = sum(e_u)
            t.u_node[n] = su / c
            self.u_sum += su
            self.u_count += c
            phi = self.phi_fixed if fixed else self.node_phi(t, n)
            t.phi_used[n] = phi
            if split or legal_row is not None or e.q0 is not None:
                self.set_bias(t, n, phi)
            else:  # no visits yet: Q = q_init everywhere
                k = cfg.c_u_max * (1.0 - phi) - cfg.rho_max * phi
                if k != 0.0:
                    e.bias = b = [k * u for u in e_u]
                    e.qb = b[:] if qi == 0.0 else [qi + v for v in b]
                else:
                    e.bias = self.zeros_float
                    e.qb = [qi] * A

    def first_play_values(self, e: Edges) -> list[float]:
        """``first_play="immediate"``: an unvisited edge is worth q_init plus what its expansion
        already knows of its return (Eq. 2's first step): p * r' - (1 - p) * violation_penalty
        with ``feasibility`` "expected" or "sample", r' with "ignore"."""
        qi = self.cfg.q_init
        if self.cfg.feasibility == "ignore":
            return [qi + r for r in e.r]
        pen = self.cfg.violation_penalty
        return [qi + p * r - (1.0 - p) * pen for p, r in zip(e.p, e.r)]

    # -- rollouts of a batch of new nodes --------------------------------------------------------
    def rollout(self, t: Tree, nodes: list[int]) -> list[float]:
        cfg = self.cfg
        alpha, H = cfg.alpha, cfg.horizon
        if H == 0:
            return [alpha * t.phi[n] for n in nodes] if alpha else [0.0] * len(nodes)
        A, gamma, beta, pen = self.A, cfg.gamma, cfg.beta, cfg.violation_penalty
        sg = self.shaping_gamma
        mode = cfg.feasibility
        zero_term = cfg.terminal_potential == "zero"
        rng = self.rng
        k = len(nodes)
        states = [t.state[n] for n in nodes]
        phis = [t.phi[n] for n in nodes]
        alive = list(range(k))        # indices into the batch still running
        disc = [1.0] * k
        g = [0.0] * k
        need_phi_each = self.use_scorer and beta != 0.0
        sample_prior = cfg.rollout_policy == "prior" and self.use_prior
        feasible = cfg.rollout_policy == "feasible"
        for step in range(H):
            m = len(alive)
            if sample_prior:
                pri = self.im.priors(states)
                u01 = rng.random(m)
                acts = np.array([min(int(np.searchsorted(np.cumsum(P), u01[j], side="right")),
                                     A - 1) for j, (P, _) in enumerate(pri)], dtype=np.int64)
            elif feasible:
                acts = self.im.feasible_actions(states, rng)
            else:
                acts = rng.integers(0, A, size=m)
            ns, ps, rs, codes = self.im.rollout_step(states, acts)
            last = step == H - 1
            if need_phi_each or (last and alpha != 0.0 and self.use_scorer):
                pn, _ = self.im.score(ns)
            else:
                pn = [0.0] * m
            if mode == "sample":
                fail = (rng.random(m) >= np.asarray(ps)).tolist()
            nxt_alive, nxt_states, nxt_phis = [], [], []
            for j in range(m):
                i = alive[j]
                f = 0.0 if (zero_term and codes[j]) else pn[j]
                rsh = rs[j] + beta * (sg * f - phis[j]) if beta != 0.0 else rs[j]
                p = ps[j]
                if mode == "expected":
                    g[i] += disc[i] * (p * rsh - (1.0 - p) * pen)
                    disc[i] *= gamma * p
                elif mode == "sample" and fail[j]:
                    g[i] -= disc[i] * pen
                    continue
                else:
                    g[i] += disc[i] * rsh
                    disc[i] *= gamma
                if codes[j]:
                    continue
                if last:
                    g[i] += disc[i] * alpha * f
                    continue
                nxt_alive.append(i)
                nxt_states.append(ns[j])
                nxt_phis.append(f)
            self.stats["rollout_steps"] += m
            alive, states, phis = nxt_alive, nxt_states, nxt_phis
            if not alive:
                break
        return g

    # -- the search -------------------------------------------------------------------------------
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
            self.expand(t, [root])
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
            self.q_bounds = _visited_q_bounds(t)
        used, reason = self.loop(t, budget)
        if reused and used == 0:
            reason = "reused"
        self.p._tree = t if cfg.reuse_subtree else None
        n = np.asarray(e.n, dtype=np.int64)
        best = _decide(e, cfg.final_action, cfg.secure_c)
        return SearchResult(
            action=int(best), visits=n, q=t.q(root), u=np.asarray(e.u, dtype=np.float64),
            prior=np.asarray(P, dtype=np.float64), value=t.value(root),
            simulations_used=used, stop_reason=reason, tree=t, stats=dict(self.stats))

    def loop_fast(self, t: Tree, budget: int) -> tuple[int, str]:
        """The loop for the common case: one leaf at a time, a tree, phi not adaptive."""
        cfg = self.cfg
        gamma, pen = cfg.gamma, cfg.violation_penalty
        max_depth = t.depth[t.root] + cfg.max_depth
        ignore_p = cfg.feasibility == "ignore"
        keyf = self.key if self.use_keys else None
        sqrt = math.sqrt
        root = t.root
        visits, value_sum, edges, terminal = t.visits, t.value_sum, t.edges, t.terminal
        depth, tphi = t.depth, t.phi
        add_node = t.add_node
        expand, rollout = self.expand, self.rollout
        expand1 = self.expand1 if self.legal_mask is None else None
        stop = cfg.adaptive_stop
        secure = cfg.secure_c if cfg.final_action == "secure" else None
        check_every = cfg.stop_check_every
        alpha = cfg.alpha
        root_e = edges[root]
        norm = cfg.normalize_q
        lo, hi = self.q_bounds
        used = 0
        reason = "budget"
        while used < budget:
            node = root
            e = root_e
            path = []
            while True:
                sq = sqrt(visits[node])
                if norm and hi - lo > _Q_SPAN_MIN:
                    inv = 1.0 / (hi - lo)
                    sc = [(q - lo) * inv + sq * x for q, x in zip(e.qb, e.x)]
                else:
                    sc = [q + sq * x for q, x in zip(e.qb, e.x)]
                a = sc.index(max(sc))
                path.append((e, a, node))
                c = e.child[a]
                if c < 0:
                    s = e.state[a]
                    c = add_node(s, node, a, depth[node] + 1, e.phi[a], e.uvlm[a], e.term[a],
                                 keyf(s) if keyf is not None else None)
                    e.child[a] = c
                node = c
                if terminal[c]:
                    g = 0.0
                    break
                e = edges[c]
                if e is None:
                    if depth[c] < max_depth:
                        if expand1 is not None:
                            expand1(t, c)
                        else:
                            expand(t, [c])
                        g = rollout(t, [c])[0] if self.cfg.horizon else alpha * tphi[c]
                    else:
                        g = alpha * tphi[c]
                    break
                if depth[c] >= max_depth:
                    g = value_sum[c] / visits[c] if visits[c] else alpha * tphi[c]
                    break
            visits[node] += 1
            value_sum[node] += g
            for e, a, node in reversed(path):
                p = 1.0 if ignore_p else e.p[a]
                if p == 1.0:
                    g = e.r[a] + gamma * g
                else:
                    g = p * (e.r[a] + gamma * g) - (1.0 - p) * pen
                en = e.n
                ew = e.w
                c = en[a] + 1
                en[a] = c
                w = ew[a] + g
                ew[a] = w
                visits[node] += 1
                value_sum[node] += g
                e.x[a] = e.cpp[a] / (1 + c)
                qb = w / c + e.bias[a]
                e.qb[a] = qb
                if norm:
                    if qb < lo:
                        lo = qb
                    if qb > hi:
                        hi = qb
            used += 1
            if stop and used < budget:
                row = root_e.n
                n1 = n2 = -1
                for x in row:
                    if x > n1:
                        n1, n2 = x, n1
                    elif x > n2:
                        n2 = x
                if n1 - n2 > budget - used and (secure is None or _leaders_agree(root_e, secure)):
                    reason = "decided"
                    break
                if (used % check_every == 0 and cfg.stop_goal_confidence > 0.0
                        and n1 >= cfg.stop_min_visits and self.goal_reached(t)
                        and (secure is None or _leaders_agree(root_e, secure))):
                    reason = "goal"
                    break
        self.q_bounds = (lo, hi)
        return used, reason

    def loop(self, t: Tree, budget: int) -> tuple[int, str]:
        cfg = self.cfg
        K = cfg.batch_size
        if K == 1 and not cfg.transpositions and self.phi_mode != "adaptive":
            return self.loop_fast(t, budget)
        vl = cfg.virtual_loss if K > 1 else 0.0
        gamma, pen, qi = cfg.gamma, cfg.violation_penalty, cfg.q_init
        max_depth = t.depth[t.root] + cfg.max_depth  # depth is counted from the first root
        ignore_p = cfg.feasibility == "ignore"
        trans = cfg.transpositions
        adaptive = self.phi_mode == "adaptive"
        use_keys = self.use_keys
        keyf = self.key
        sqrt = math.sqrt
        root = t.root
        visits, value_sum, edges, terminal = t.visits, t.value_sum, t.edges, t.terminal
        depth, tphi = t.depth, t.phi
        table = t.table
        add_node = t.add_node
        stop = cfg.adaptive_stop
        secure = cfg.secure_c if cfg.final_action == "secure" else None
        check_every = cfg.stop_check_every
        alpha = cfg.alpha
        norm = cfg.normalize_q
        lo, hi = self.q_bounds
        used = 0
        reason = "budget"
        while used < budget:
            k = min(K, budget - used)
            paths = []
            leaves = []
            for _ in range(k):
                node = root
                path = []
                onpath = {root} if trans else None
                cyc = False
                e = edges[node]
                while e is not None and depth[node] < max_depth:
                    if adaptive:
                        ph = self.node_phi(t, node)
                        if abs(ph - t.phi_used[node]) > 1e-3:
                            self.set_bias(t, node, ph)
                    sq = sqrt(visits[node])
                    if norm and hi - lo > _Q_SPAN_MIN:
                        inv = 1.0 / (hi - lo)
                        sc = [(q - lo) * inv + sq * x for q, x in zip(e.qb, e.x)]
                    else:
                        sc = [q + sq * x for q, x in zip(e.qb, e.x)]
                    a = sc.index(max(sc))
                    path.append((e, a, node))
                    ch = e.child
                    c = ch[a]
                    if c < 0:
                        s = e.state[a]
                        key = keyf(s) if use_keys else None
                        c = table.get(key, -1) if trans else -1
                        if c < 0:
                            c = add_node(s, node, a, depth[node] + 1, e.phi[a], e.uvlm[a],
                                         e.term[a], key)
                        ch[a] = c
                    if vl:
                        en = e.n
                        en[a] += 1
                        e.w[a] -= vl
                        e.qb[a] = e.w[a] / en[a] + e.bias[a]
                        e.x[a] = e.cpp[a] / (1 + en[a])
                        visits[node] += 1
                    if trans:
                        if c in onpath:
                            cyc = True
                            node = c
                            break
                        onpath.add(c)
                    node = c
                    if terminal[c]:
                        break
                    e = edges[c]
                paths.append(path)
                leaves.append((node, cyc))
            # evaluate the leaves: expand and roll out the new ones (each once per batch)
            if k == 1:
                node, cyc = leaves[0]
                new = [node] if (not cyc and edges[node] is None and not terminal[node]
                                 and depth[node] < max_depth) else ()
            else:
                new = []
                seen = set()
                for node, cyc in leaves:
                    if (not cyc and edges[node] is None and not terminal[node]
                            and depth[node] < max_depth and node not in seen):
                        seen.add(node)
                        new.append(node)
            vals = {}
            if new:
                self.expand(t, new)
                for node, v in zip(new, self.rollout(t, new)):
                    vals[node] = v
            for path, (leaf, cyc) in zip(paths, leaves):
                if cyc:
                    g = value_sum[leaf] / visits[leaf] if visits[leaf] else qi
                elif terminal[leaf]:
                    g = 0.0
                elif leaf in vals:
                    g = vals[leaf]
                else:  # at max_depth, or already expanded in this batch by another path
                    g = value_sum[leaf] / visits[leaf] if visits[leaf] else alpha * tphi[leaf]
                if not cyc:
                    visits[leaf] += 1
                    value_sum[leaf] += g
                for e, a, node in reversed(path):
                    p = 1.0 if ignore_p else e.p[a]
                    if p == 1.0:
                        g = e.r[a] + gamma * g
                    else:
                        g = p * (e.r[a] + gamma * g) - (1.0 - p) * pen
                    en = e.n
                    ew = e.w
                    if vl:
                        ew[a] += g + vl
                    else:
                        c = en[a] + 1
                        en[a] = c
                        ew[a] += g
                        visits[node] += 1
                        e.x[a] = e.cpp[a] / (1 + c)
                    qb = ew[a] / en[a] + e.bias[a]
                    e.qb[a] = qb
                    if norm:
                        lo, hi = min(lo, qb), max(hi, qb)
                    value_sum[node] += g
            used += k
            if stop and used < budget:
                row = edges[root].n
                n1 = n2 = -1
                for x in row:
                    if x > n1:
                        n1, n2 = x, n1
                    elif x > n2:
                        n2 = x
                if n1 - n2 > budget - used and (secure is None
                                                 or _leaders_agree(edges[root], secure)):
                    reason = "decided"
                    break
                if (used % check_every < k and cfg.stop_goal_confidence > 0.0
                        and n1 >= cfg.stop_min_visits and self.goal_reached(t)
                        and (secure is None or _leaders_agree(edges[root], secure))):
                    reason = "goal"
                    break
        self.q_bounds = (lo, hi)
        return used, reason

    def goal_reached(self, t: Tree) -> bool:
        """Does the most visited line reach the goal with p_success product >= the threshold?"""
        node, conf, seen = t.root, 1.0, set()
        thr = self.cfg.stop_goal_confidence
        while t.edges[node] is not None and node not in seen:
            seen.add(node)
            e = t.edges[node]
            a = e.n.index(max(e.n))
            if e.n[a] == 0:
                return False
            conf *= e.p[a]
            if conf < thr:
                return False
            code = e.term[a]
            if code == TERM_GOAL:
                return True
            if code:
                return False
            node = e.child[a]
            if node < 0:
                return False
        return False


def _renormalised(P, keep) -> list[float]:
    """The prior over the kept actions, summing to 1 (uniform over them if they had none)."""
    tot = sum(v for v, ok in zip(P, keep) if ok)
    c = sum(keep)
    return [(v / tot if tot > 0 else 1.0 / c) if ok else 0.0 for v, ok in zip(P, keep)]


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
    e.prior = _renormalised(e.prior, keep)
    e.cpp = [c_puct * p for p in e.prior]
    e.x = [v / (1 + m) for v, m in zip(e.cpp, e.n)]
    e.legal = keep
    e.u = [u if k else 0.0 for u, k in zip(e.u, keep)]
    e.qb = [q if k else _NEG_INF for q, k in zip(e.qb, keep)]
    return True


def _most_visited(e: Edges) -> int:
    """The legal root action with the most visits (ties: the lowest index)."""
    n, legal = e.n, e.legal
    return max((a for a in range(len(n)) if legal is None or legal[a]), key=lambda a: (n[a], -a))


def _secure_action(e: Edges, c: float) -> int:
    """The "secure child": the visited legal action with the highest lower confidence bound
    Q + bias - c / sqrt(N), where bias is Eq. 5's uncertainty term (c_u(phi) - rho(phi)) * u.

    Most visited is the right choice once visits follow Q; with a confident, wrong prior and a
    budget of tens of simulations they follow P: one action the prior likes keeps the plurality
    while the visits of several equally good alternatives are split between them. The bound
    asks for both a good value and enough visits to believe it (ties: more visits, then the
    lowest index). No visited action: the most visited rule's answer."""
    n, qb, legal = e.n, e.qb, e.legal
    best, key = -1, None
    for a in range(len(n)):
        na = n[a]
        if na == 0 or (legal is not None and not legal[a]):
            continue
        k = (qb[a] - c / math.sqrt(na), na, -a)
        if key is None or k > key:
            best, key = a, k
    return best if best >= 0 else _most_visited(e)


def _decide(e: Edges, rule: str, c: float) -> int:
    """The root action a search returns, by ``PlannerConfig.final_action``."""
    return _secure_action(e, c) if rule == "secure" else _most_visited(e)


def _leaders_agree(e: Edges, c: float) -> bool:
    """The adaptive stop's extra condition under ``final_action="secure"``: a decision is only
    final when the most visited action is also the secure one (otherwise the visits left could
    still change which one that is, so the search goes on)."""
    return _most_visited(e) == _secure_action(e, c)


def _expand_rows(idx, A, ns, ps, uw, phs, uvs, rs, codes):
    """Scatter the results of the legal actions ``idx`` into rows of A (illegal: inert)."""
    e_state = [None] * A
    e_p = [0.0] * A
    e_uw = [0.0] * A
    e_phi = [0.0] * A
    e_uv = [0.0] * A
    e_rw = [0.0] * A
    e_tc = [TERM_END] * A
    for j, a in enumerate(idx):
        e_state[a] = ns[j]
        e_p[a] = ps[j]
        e_uw[a] = uw[j]
        e_phi[a] = phs[j]
        e_uv[a] = uvs[j]
        e_rw[a] = rs[j]
        e_tc[a] = codes[j]
    return e_state, e_p, e_uw, e_phi, e_uv, e_rw, e_tc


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


__all__ = ["Planner", "SearchResult", "search"]
