"""Small models shared by the planner tests (imported, not a conftest)."""

from __future__ import annotations

import numpy as np


class Bandit:
    """Root 0 -> action a -> terminal leaf ("leaf", a) with reward[a], p[a], u_wm[a]."""

    def __init__(self, rewards, p=None, u=None):
        self.rewards = list(rewards)
        self.num_actions = len(self.rewards)
        self.p = list(p) if p is not None else [1.0] * self.num_actions
        self.u = list(u) if u is not None else [0.0] * self.num_actions

    def step(self, states, actions):
        a = actions.tolist()
        return ([("leaf", x) for x in a], np.array([self.p[x] for x in a]),
                np.array([self.u[x] for x in a]))

    def reward(self, states, actions, next_states):
        return np.array([self.rewards[s[1]] for s in next_states])

    def is_terminal(self, states):
        return np.array([isinstance(s, tuple) for s in states])


class TwoBranches:
    """Two subtrees of equal rewards; every edge below root action 1 has u_wm = ``u_hi``.

    States are action tuples, terminal at ``depth``; the reward of an edge depends only on its
    depth and last action within the subtree, so both branches have the same mean."""

    def __init__(self, depth=3, branching=2, u_hi=1.0, seed=0):
        self.num_actions = branching
        self.depth = depth
        self.u_hi = u_hi
        rng = np.random.default_rng(seed)
        self.table = rng.uniform(0.0, 0.3, size=(depth, branching))

    def step(self, states, actions):
        ns = [s + (int(a),) for s, a in zip(states, actions)]
        u = [self.u_hi if s[0] == 1 else 0.0 for s in ns]
        return ns, np.ones(len(ns)), np.array(u)

    def reward(self, states, actions, next_states):
        return np.array([0.0 if len(s) == 1 else self.table[len(s) - 1, s[-1]]
                         for s in next_states])

    def is_terminal(self, states):
        return np.array([len(s) >= self.depth for s in states])


class Counter:
    """A deterministic chain whatever the action: s -> s + 1, r = 0.1 * s', Phi = s / 10."""

    def __init__(self, num_actions=3, length=10):
        self.num_actions = num_actions
        self.length = length

    def step(self, states, actions):
        return [s + 1 for s in states], np.ones(len(states)), np.zeros(len(states))

    def reward(self, states, actions, next_states):
        return np.array([0.1 * s for s in next_states])

    def is_terminal(self, states):
        return np.array([s >= self.length for s in states])

    def score(self, states):
        return np.array([min(1.0, s / 10) for s in states]), np.zeros(len(states))


class HashPotential:
    """A state-only potential Phi(s) in [0, 1] from a hash of the state (a ProgressScorer)."""

    def score(self, states):
        phi = [(hash(s) % 1000) / 999.0 for s in states]
        return np.array(phi), np.zeros(len(states))
