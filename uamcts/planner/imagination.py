"""The models as one search sees them: batched calls with their contracts checked, memoised by
state key, and counted.

:class:`Imagination` is what a search asks of the world model, the task, the scorer and the
prior: ``step`` and ``outcomes`` for a batch of transitions, ``score`` and ``priors`` for a batch
of states, every action from one state at once (``imagine_all``), and the rollout's steps and
action choices. The memo tables are :class:`SearchCaches`, owned by the
:class:`~uamcts.planner.search.Planner` so that they outlive one search (a replanning agent asks
about the same states again).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Hashable

import numpy as np

from uamcts.planner.protocols import ProtocolError
from uamcts.planner.tree import TERM_END, TERM_GOAL, TERM_NONE


def checked_vector(x: Any, n: int, what: str, who: str) -> list[float]:
    """One float per item of a batch of ``n`` (a list, a 1-d array or anything array-like), or a
    ProtocolError naming ``who`` and ``what``."""
    tx = type(x)
    if tx is np.ndarray and x.ndim == 1:
        out = x.tolist()
    elif tx is list:
        out = x
    else:
        out = np.asarray(x, dtype=np.float64).reshape(-1).tolist()
    if len(out) != n:
        raise ProtocolError(f"{who} returned {len(out)} values of {what} for a batch of {n}")
    return out


#: Most states whose every action is memoised (entries hold A next states: about 25 kB each).
IMAGINED_CACHE_SIZE = 8192


class LRU(dict):
    """A dict cleared when full (cheap; caches hold small tuples)."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def put(self, k, v):
        """Store ``v`` under ``k``, emptying the table first when it is full."""
        if len(self) >= self.size:
            self.clear()
        self[k] = v


@dataclass
class SearchCaches:
    """Memo tables keyed by state key: the prior's distribution, the scorer's (Phi, u_vlm), the
    actions the world model believes feasible (rollouts), and every action's imagined outcome."""

    prior: LRU
    score: LRU
    feasible: LRU
    imagined: LRU

    @classmethod
    def sized(cls, size: int) -> "SearchCaches":
        # each imagined entry holds A next states: bounded apart from the small-tuple caches
        return cls(LRU(size), LRU(size), LRU(size), LRU(min(size, IMAGINED_CACHE_SIZE)))


class Imagination:
    """Batched model calls for one search. ``stats`` is the search's counter dict, updated in
    place (wm_calls, wm_transitions, scorer_calls, scorer_states, prior_calls, cache_hits)."""

    def __init__(self, A: int, wm: Any, scorer: Any, prior: Any, task: Any, *, use_prior: bool,
                 use_scorer: bool, key: Callable[[Any], Hashable], caches: SearchCaches | None,
                 feasible_threshold: float, stats: dict[str, int]):
        self.A, self.wm, self.scorer, self.prior, self.task = A, wm, scorer, prior, task
        self.use_prior, self.use_scorer, self.key = use_prior, use_scorer, key
        self.caching = caches is not None
        self.caches = caches
        self.feasible_threshold = feasible_threshold
        self.stats = stats
        self.is_goal = getattr(task, "is_goal", None)
        self.prior_batch = getattr(prior, "distributions", None) if use_prior else None
        # the search tells a uniform prior by identity (``P is uniform``): one shared list
        self.uniform = [1.0 / A] * A
        self.arange = np.arange(A, dtype=np.int64)
        self.zeros_int = [0] * A

    def step(self, states: list, actions: np.ndarray):
        """``world_model.step`` on a batch: (next states, p_success in [0, 1], u_wm) as lists."""
        n = len(states)
        out = self.wm.step(states, actions)
        try:
            ns, p, u = out
        except (TypeError, ValueError):
            raise ProtocolError("world_model.step must return (next_states, p_success, u_wm)") \
                from None
        ns = list(ns)
        if len(ns) != n:
            raise ProtocolError(f"world_model.step returned {len(ns)} next states for a batch "
                                f"of {n}")
        p = checked_vector(p, n, "p_success", "world_model.step")
        if min(p) < 0.0 or max(p) > 1.0:
            raise ProtocolError("world_model.step returned p_success outside [0, 1]")
        u = checked_vector(u, n, "u_wm", "world_model.step")
        st = self.stats
        st["wm_calls"] += 1
        st["wm_transitions"] += n
        return ns, p, u

    def score(self, states: list):
        """(Phi, u_vlm) of a batch of states, as lists; zeros without a scorer (or when the config
        needs no Phi); memoised by state key with ``cache`` on."""
        n = len(states)
        if not self.use_scorer:
            z = [0.0] * n
            return z, z
        if self.caching:
            cache, key = self.caches.score, self.key
            keys = [key(s) for s in states]
            phi = [0.0] * n
            uv = [0.0] * n
            miss = []
            for i, k in enumerate(keys):
                hit = cache.get(k)
                if hit is None:
                    miss.append(i)
                else:
                    phi[i], uv[i] = hit
            self.stats["cache_hits"] += n - len(miss)
            if miss:
                mp, mu = self._score([states[i] for i in miss])
                for j, i in enumerate(miss):
                    phi[i] = mp[j]
                    uv[i] = mu[j]
                    cache.put(keys[i], (mp[j], mu[j]))
            return phi, uv
        return self._score(states)

    def _score(self, states):
        n = len(states)
        out = self.scorer.score(states)
        try:
            phi, uv = out
        except (TypeError, ValueError):
            raise ProtocolError("scorer.score must return (phi, u_vlm)") from None
        phi = checked_vector(phi, n, "phi", "scorer.score")
        if min(phi) < 0.0 or max(phi) > 1.0:
            raise ProtocolError("scorer.score returned a progress phi outside [0, 1]")
        uv = checked_vector(uv, n, "u_vlm", "scorer.score")
        self.stats["scorer_calls"] += 1
        self.stats["scorer_states"] += n
        return phi, uv

    def priors(self, states: list) -> list[tuple[list[float], float]]:
        """(P(a|s), u_pi) of each state; uniform (the shared list) and 0 without a prior; memoised
        by state key with ``cache`` on."""
        if not self.use_prior:
            return [(self.uniform, 0.0)] * len(states)
        if self.caching:
            cache, key = self.caches.prior, self.key
            keys = [key(s) for s in states]
            out: list = [cache.get(k) for k in keys]
            miss = [i for i, o in enumerate(out) if o is None]
            self.stats["cache_hits"] += len(states) - len(miss)
            if miss:
                got = self._priors([states[i] for i in miss])
                for j, i in enumerate(miss):
                    out[i] = got[j]
                    cache.put(keys[i], got[j])
            return out
        return self._priors(states)

    def _priors(self, states):
        A = self.A
        if self.prior_batch is not None:
            probs, upi = self.prior_batch(states)
            probs = np.asarray(probs, dtype=np.float64)
            if probs.shape != (len(states), A):
                raise ProtocolError(f"prior.distributions returned shape {probs.shape}, "
                                    f"expected ({len(states)}, {A})")
            upi = checked_vector(upi, len(states), "u_pi", "prior.distributions")
            rows = [(probs[i], upi[i]) for i in range(len(states))]
        else:
            rows = [self.prior.distribution(s) for s in states]
        self.stats["prior_calls"] += len(states)
        out = []
        for probs, upi in rows:
            pr = np.asarray(probs, dtype=np.float64).reshape(-1)
            if pr.size != A:
                raise ProtocolError(f"the prior gave {pr.size} probabilities for {A} actions")
            if not np.all(np.isfinite(pr)) or pr.min() < 0 or abs(pr.sum() - 1.0) > 1e-4:
                raise ProtocolError("the prior's probabilities must be finite, >= 0 and sum to 1")
            upi = float(upi)
            if not math.isfinite(upi) or upi < 0:
                raise ProtocolError(f"the prior's u_pi must be finite and >= 0, got {upi}")
            out.append(((pr / pr.sum()).tolist(), upi))
        return out

    def outcomes(self, states, actions, next_states):
        """Task reward and terminal codes (TERM_*) of a batch of transitions, as lists."""
        task, n = self.task, len(states)
        r = checked_vector(task.reward(states, actions, next_states), n, "reward", "task.reward")
        term = task.is_terminal(next_states)
        term = term.tolist() if type(term) is np.ndarray else list(term)
        if len(term) != n:
            raise ProtocolError(f"task.is_terminal returned {len(term)} values for {n} states")
        if not any(term):
            return r, self.zeros_int if n == self.A else [0] * n
        if self.is_goal is not None:
            goal = self.is_goal(next_states)
            goal = goal.tolist() if type(goal) is np.ndarray else list(goal)
            if len(goal) != n:
                raise ProtocolError(f"task.is_goal returned {len(goal)} values for {n} states")
        else:
            goal = [x > 0 for x in r]
        return r, [(TERM_GOAL if g else TERM_END) if x else TERM_NONE
                   for x, g in zip(term, goal)]

    def imagine_all(self, s) -> tuple:
        """Every action imagined from ``s``: (next states, p_success, u_wm, rewards, codes).

        With ``cache`` on, memoised by the state's key (as prior and scorer calls are): a search
        expands the same few states again and again (T1 with the ``wm`` method: 2,815 expansions
        of 292 distinct states), and rollouts read their steps from here as well.
        """
        cache = self.caches.imagined if self.caching else None
        if cache is not None:
            k = self.key(s)
            hit = cache.get(k)
            if hit is not None:
                self.stats["cache_hits"] += 1
                return hit
        sb = [s] * self.A
        ns, ps, uw = self.step(sb, self.arange)
        rs, codes = self.outcomes(sb, self.arange, ns)
        row = (ns, ps, uw, rs, codes)
        if cache is not None:
            cache.put(k, row)
        return row

    def rollout_step(self, states: list, acts: np.ndarray) -> tuple[list, list, list, list]:
        """One imagined step per state: next states, p_success, rewards and terminal codes.

        A state whose every action is memoised (:meth:`imagine_all`) is read from there; the
        others go to the world model and the task in one batch.
        """
        cache = self.caches.imagined if self.caching else None
        if cache is None:
            ns, ps, _ = self.step(states, acts)
            rs, codes = self.outcomes(states, acts, ns)
            return ns, ps, rs, codes
        m = len(states)
        key = self.key
        rows = [cache.get(key(s)) for s in states]
        ns, ps, rs, codes = [None] * m, [0.0] * m, [0.0] * m, [0] * m
        miss = []
        for j, row in enumerate(rows):
            if row is None:
                miss.append(j)
            else:
                a = int(acts[j])
                ns[j], ps[j], rs[j], codes[j] = row[0][a], row[1][a], row[3][a], row[4][a]
        self.stats["cache_hits"] += m - len(miss)
        if miss:
            sm = [states[j] for j in miss]
            am = np.asarray(acts)[miss]
            mn, mp, _ = self.step(sm, am)
            mr, mc = self.outcomes(sm, am, mn)
            for i, j in enumerate(miss):
                ns[j], ps[j], rs[j], codes[j] = mn[i], mp[i], mr[i], mc[i]
        return ns, ps, rs, codes

    def feasible_actions(self, states: list, rng: np.random.Generator) -> np.ndarray:
        """One action per state, uniform over those the world model believes feasible.

        With ``cache`` on, the feasible set of a state is memoised by its key (as prior and scorer
        calls are): rollouts start again and again from the same few imagined states.
        """
        A, m = self.A, len(states)
        thr = self.feasible_threshold
        rows: list = [None] * m
        cache = self.caches.feasible if self.caching else None
        keys = [self.key(s) for s in states] if cache is not None else None
        if cache is not None:
            rows = [cache.get(k) for k in keys]
        miss = [j for j in range(m) if rows[j] is None]
        if miss:
            if self.caching:  # the rollout's step then reads its row from the same entry
                ps = np.array([self.imagine_all(states[j])[1] for j in miss], dtype=np.float64)
            else:
                sb = [states[j] for j in miss for _ in range(A)]
                _, ps, _ = self.step(sb, np.tile(self.arange, len(miss)))
                ps = np.asarray(ps, dtype=np.float64).reshape(len(miss), A)
            for i, j in enumerate(miss):
                ok = np.flatnonzero(ps[i] >= thr)
                rows[j] = ok if ok.size else self.arange
                if cache is not None:
                    cache.put(keys[j], rows[j])
        u01 = rng.random(m)
        return np.array([r[min(int(u * r.size), r.size - 1)] for r, u in zip(rows, u01)],
                        dtype=np.int64)
