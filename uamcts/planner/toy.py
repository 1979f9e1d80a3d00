"""Small models that implement the planner's protocols: for tests, benchmarks and examples.

- :class:`TrivialModel`  a model that costs next to nothing (the planner's own speed)
- :class:`TreeMDP`       a random deterministic tree MDP, solved exactly by value iteration
- :class:`ChainMDP`      a deceptive chain: an immediate small reward or a far large one
- :class:`FactWorld`     a household-like fact world: ordered sub-goals, infeasible actions
                         (low p_success), an uncertain world model, a progress scorer and a
                         noisy prior; order-independent facts make transpositions matter
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class TrivialModel:
    """A = ``num_actions``; a state is its depth (an int), terminal at ``max_depth``; rewards
    are a fixed small random table over (depth, action). Costs next to nothing, so that a
    benchmark on it measures the planner itself."""

    def __init__(self, num_actions: int = 16, max_depth: int = 20, u: float = 0.01,
                 reward_scale: float = 0.01, seed: int = 0):
        self.num_actions = num_actions
        self.max_depth = max_depth
        self._ones = np.ones(4096)
        self._u = np.full(4096, u)
        rng = np.random.default_rng(seed)
        self._r = (reward_scale * rng.random((max_depth + 1, num_actions))).tolist()

    def initial(self) -> int:
        return 0

    def step(self, states, actions):
        b = len(states)
        return [d + 1 for d in states], self._ones[:b], self._u[:b]

    def reward(self, states, actions, next_states):
        r = self._r
        return [r[d][a] for d, a in zip(next_states, actions.tolist())]

    def is_terminal(self, states):
        m = self.max_depth
        return [d >= m for d in states]


class TreeMDP:
    """Deterministic tree MDP: states are action tuples, terminal at ``depth``.

    Edge rewards are N(0, 1) draws (``deceptive=True`` adds a trap: action 0 pays +0.5 at once
    and only small rewards after). Optional per-edge ``p_success`` and ``u_wm`` tables come from
    the same seed. :meth:`optimal_q` is exact backward induction (value iteration on a tree).
    """

    def __init__(self, branching: int = 3, depth: int = 3, seed: int = 0, gamma: float = 1.0,
                 p_fail: float = 0.0, u_scale: float = 0.0, deceptive: bool = False):
        self.num_actions = branching
        self.depth = depth
        self.gamma = gamma
        rng = np.random.default_rng(seed)
        self.rewards: dict[tuple, float] = {}
        self.p: dict[tuple, float] = {}
        self.u: dict[tuple, float] = {}

        def build(path: tuple) -> None:
            if len(path) == depth:
                return
            for a in range(branching):
                child = path + (a,)
                r = float(rng.normal())
                if deceptive:
                    r = 0.5 if child == (0,) else (0.05 * r if child[0] == 0 else r)
                self.rewards[child] = r
                self.p[child] = 1.0 - p_fail * float(rng.random())
                self.u[child] = u_scale * float(rng.random())
                build(child)

        build(())

    def step(self, states: Sequence[tuple], actions):
        ns = [s + (int(a),) for s, a in zip(states, actions)]
        return (ns, np.array([self.p[s] for s in ns]), np.array([self.u[s] for s in ns]))

    def reward(self, states, actions, next_states):
        return np.array([self.rewards[s] for s in next_states])

    def is_terminal(self, states):
        return np.array([len(s) >= self.depth for s in states])

    def optimal_q(self, state: tuple = (), penalty: float = 0.0) -> np.ndarray:
        """Q*(state, a) with the planner's p_success semantics (failure ends with -penalty)."""
        def v(s):
            if len(s) >= self.depth:
                return 0.0
            return max(q(s, a) for a in range(self.num_actions))

        def q(s, a):
            c = s + (a,)
            p = self.p[c]
            return p * (self.rewards[c] + self.gamma * v(c)) - (1 - p) * penalty

        return np.array([q(state, a) for a in range(self.num_actions)])


class ChainMDP:
    """States 0..length; action 0 ("quit") pays ``bait`` and ends, action 1 moves on (reward 0),
    reaching the end pays ``prize``. With prize * gamma^(length-1) > bait, going on is optimal
    although every short look-ahead prefers to quit."""

    def __init__(self, length: int = 6, bait: float = 0.3, prize: float = 1.0):
        self.num_actions = 2
        self.length = length
        self.bait = bait
        self.prize = prize

    def step(self, states, actions):
        ns = [("quit", s) if a == 0 else s + 1 for s, a in zip(states, actions.tolist())]
        return ns, np.ones(len(ns)), np.zeros(len(ns))

    def reward(self, states, actions, next_states):
        return np.array([self.bait if isinstance(n, tuple) else
                         (self.prize if n == self.length else 0.0) for n in next_states])

    def is_terminal(self, states):
        return np.array([isinstance(s, tuple) or s >= self.length for s in states])


class FactWorld:
    """``n`` ordered sub-goals (facts) to make true; action i sets fact i, action n + i clears it.

    Setting fact i needs fact i-1 for the ``ordered`` ones (a precondition: otherwise
    p_success = ``p_infeasible``); the rest may be set in any order (transpositions). Reward 1 on
    reaching all facts (the goal, terminal). The world model's uncertainty ``u_wm`` is high on
    ``risky`` actions, whose success is also lower. States are tuples of bools with a ``.key``-free
    hashable identity (the tuple itself).
    """

    def __init__(self, n: int = 5, ordered: int = 3, p_infeasible: float = 0.05,
                 risky: Sequence[int] = (), p_risky: float = 0.6, u_risky: float = 0.8,
                 u_base: float = 0.05):
        self.n = n
        self.ordered = ordered
        self.num_actions = 2 * n
        self.p_infeasible = p_infeasible
        self.risky = set(risky)
        self.p_risky = p_risky
        self.u_risky = u_risky
        self.u_base = u_base

    def initial(self) -> tuple:
        return (False,) * self.n

    def feasible(self, s: tuple, a: int) -> bool:
        i = a % self.n
        if a < self.n and i < self.ordered and i > 0 and not s[i - 1]:
            return False
        return True

    def apply(self, s: tuple, a: int) -> tuple:
        i = a % self.n
        if not self.feasible(s, a):
            return s
        lst = list(s)
        lst[i] = a < self.n
        return tuple(lst)

    def step(self, states, actions):
        ns, p, u = [], [], []
        for s, a in zip(states, actions.tolist()):
            ok = self.feasible(s, a)
            ns.append(self.apply(s, a))
            risky = a in self.risky
            p.append((self.p_risky if risky else 1.0) if ok else self.p_infeasible)
            u.append(self.u_risky if risky else self.u_base)
        return ns, np.array(p), np.array(u)

    def reward(self, states, actions, next_states):
        return np.array([1.0 if all(n) and not all(s) else 0.0
                         for s, n in zip(states, next_states)])

    def is_terminal(self, states):
        return np.array([all(s) for s in states])

    def is_goal(self, states):
        return self.is_terminal(states)

    # a scorer and a prior for this world
    def scorer(self, u_vlm: float = 0.05) -> "FactScorer":
        return FactScorer(self, u_vlm)

    def prior(self, sharpness: float = 3.0, noise: float = 0.5, seed: int = 0) -> "FactPrior":
        return FactPrior(self, sharpness, noise, seed)

    def execute(self, s: tuple, a: int, rng: np.random.Generator) -> tuple:
        """The "real" outcome of an action (infeasible / risky actions may fail)."""
        ok = self.feasible(s, a)
        p = (self.p_risky if a in self.risky else 1.0) if ok else 0.0
        return self.apply(s, a) if rng.random() < p else s


class FactScorer:
    def __init__(self, world: FactWorld, u_vlm: float):
        self.world, self.u = world, u_vlm

    def score(self, states):
        n = self.world.n
        return np.array([sum(s) / n for s in states]), np.full(len(states), self.u)


class FactPrior:
    """Prefers the first missing fact's action (``sharpness``), plus fixed per-state noise."""

    def __init__(self, world: FactWorld, sharpness: float, noise: float, seed: int):
        self.world, self.sharpness, self.noise, self.seed = world, sharpness, noise, seed

    def distribution(self, state):
        w = self.world
        rng = np.random.default_rng(hash((self.seed,) + tuple(state)) & 0xFFFFFFFF)
        logits = self.noise * rng.normal(size=w.num_actions)
        missing = [i for i in range(w.n) if not state[i]]
        if missing:
            logits[missing[0]] += self.sharpness
        p = np.exp(logits - logits.max())
        p /= p.sum()
        from uamcts.planner.protocols import normalised_entropy
        return p, normalised_entropy(p)


__all__ = ["TrivialModel", "TreeMDP", "ChainMDP", "FactWorld", "FactScorer", "FactPrior"]
