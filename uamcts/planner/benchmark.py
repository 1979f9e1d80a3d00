"""Speed of the planner, for ``uamcts bench --json`` (never asserted by tests).

:func:`measure` returns a flat dict of numbers:

- ``planner_sims_per_s``: simulations per second on :class:`TrivialModel` (16 actions, depth up
  to 20, no rollout; the ``full`` preset's hybrid UCB with a nonzero uncertainty term), best of
  three runs. The model costs about 3 us a step, so this measures the tree.
- ``planner_sims_per_cpu_s``: the same per second of process CPU time (steadier on a shared
  machine).
- ``planner_ensemble_transitions_per_s``: imagined transitions per second (expansions plus
  rollouts of H = 10) through a 5-member MLP ensemble (numpy, 48 -> 64 -> 33 per member), with
  batched leaves (``batch_size=16``); ``..._sequential`` is the same with one leaf at a time.
- ``reference_puct_sims_per_s``: a plain-Python node-based PUCT (the textbook form, one object
  per node) on the same trivial model, as a yardstick on the same machine.
- ``ext_*``: simulations per decision and success over a few episodes of
  :class:`~uamcts.planner.toy.FactWorld` for the paper's form and each extension.
"""

from __future__ import annotations

import math
import os
import platform
import time
from typing import Any

import numpy as np

from uamcts.planner.config import preset
from uamcts.planner.search import Planner
from uamcts.planner.toy import FactWorld, TrivialModel


class MLPEnsemble:
    """A 5-member ensemble of 1-hidden-layer MLPs over (state, one-hot action), in numpy.

    ``step`` returns the members' mean next state, ``sigmoid(mean logit)`` as p_success and the
    mean variance of the members' predictions as u_wm. States are float32 vectors.
    """

    def __init__(self, state_dim: int = 32, num_actions: int = 16, hidden: int = 64,
                 members: int = 5, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.num_actions = num_actions
        self.state_dim = state_dim
        d_in = state_dim + num_actions
        self.w1 = (rng.normal(size=(members, d_in, hidden)) / math.sqrt(d_in)).astype(np.float32)
        self.b1 = np.zeros((members, 1, hidden), dtype=np.float32)
        self.w2 = (rng.normal(size=(members, hidden, state_dim + 1)) * 0.1 /
                   math.sqrt(hidden)).astype(np.float32)
        self.eye = np.eye(num_actions, dtype=np.float32)

    def step(self, states, actions):
        x = np.stack(states)
        inp = np.concatenate([x, self.eye[actions]], axis=1)
        h = np.tanh(np.matmul(inp[None], self.w1) + self.b1)
        out = np.matmul(h, self.w2)                          # [M, B, D + 1]
        delta = out[..., :-1]
        mean = delta.mean(axis=0)
        u = delta.var(axis=0).mean(axis=1)
        p = 1.0 / (1.0 + np.exp(-(out[..., -1].mean(axis=0) + 3.0)))
        nxt = x + mean
        return list(nxt), p, u

    def reward(self, states, actions, next_states):
        return np.zeros(len(states))

    def is_terminal(self, states):
        return np.zeros(len(states), dtype=bool)


class _RefNode:
    __slots__ = ("state", "children", "n", "w", "visits", "terminal", "reward")

    def __init__(self, state, reward, terminal):
        self.state, self.reward, self.terminal = state, reward, terminal
        self.children = None
        self.n = 0
        self.w = 0.0
        self.visits = 0


def reference_puct(model, root_state, sims: int, c_puct: float = 1.25,
                   gamma: float = 0.95) -> int:
    """Plain node-based PUCT (uniform prior, no rollout): the textbook implementation."""
    A = model.num_actions
    acts = np.arange(A)
    p = 1.0 / A

    def expand(node):
        ns, _, _ = model.step([node.state] * A, acts)
        r = model.reward([node.state] * A, acts, ns)
        t = model.is_terminal(ns)
        node.children = [_RefNode(s, x, bool(y)) for s, x, y in zip(ns, r, t)]

    root = _RefNode(root_state, 0.0, False)
    expand(root)
    root.visits = 1
    for _ in range(sims):
        node, path = root, [root]
        while node.children is not None:
            sq = c_puct * p * math.sqrt(node.visits)
            best, bc = -math.inf, None
            for ch in node.children:
                s = (ch.w / ch.n if ch.n else 0.0) + sq / (1 + ch.n)
                if s > best:
                    best, bc = s, ch
            node = bc
            path.append(node)
            if node.terminal:
                break
        if not node.terminal and node.children is None:
            expand(node)
        g = 0.0
        for nd in reversed(path):  # W of a node = returns from its incoming edge on
            g = nd.reward + gamma * g
            nd.visits += 1
            nd.n += 1
            nd.w += g
    return max(range(A), key=lambda a: root.children[a].n)


def _best_rate(fn, repeats: int, clock=time.perf_counter) -> float:
    best = 0.0
    for _ in range(repeats):
        t0 = clock()
        count = fn()
        best = max(best, count / max(clock() - t0, 1e-9))
    return best


def _sims_trivial(n: int) -> int:
    m = TrivialModel(num_actions=16, max_depth=20)
    r = Planner(preset("full", num_simulations=n, horizon=0)).search(0, m, rng=0)
    return r.simulations_used


def _ensemble(n: int, batch: int) -> int:
    m = MLPEnsemble()
    root = np.zeros(m.state_dim, dtype=np.float32)
    c = preset("wm", num_simulations=n, horizon=10, batch_size=batch)
    r = Planner(c).search(root, m, rng=0)
    return r.stats["wm_transitions"]


def extension_effects(episodes: int = 6, budget: int = 200, max_steps: int = 12
                      ) -> dict[str, dict[str, float]]:
    """Simulations per decision and success on FactWorld, the paper's form vs each extension."""
    variants: dict[str, dict[str, Any]] = {
        "paper": {},
        "transpositions": {"transpositions": True},
        "reuse_subtree": {"reuse_subtree": True},
        "adaptive_stop": {"adaptive_stop": True},
        "adaptive_stop+phi_adaptive": {"adaptive_stop": True, "phi": "adaptive"},
        "batch_16": {"batch_size": 16},
        "cache": {"cache": True},
        "all": {"transpositions": True, "reuse_subtree": True, "adaptive_stop": True,
                "cache": True},
    }
    out = {}
    for name, kw in variants.items():
        sims, calls, prior_calls, decisions, successes = 0, 0, 0, 0, 0
        for ep in range(episodes):
            w = FactWorld(n=6, ordered=4, risky=(4,), p_risky=0.7, u_risky=0.6)
            sc, pr = w.scorer(), w.prior(seed=ep)
            planner = Planner(preset("full", num_simulations=budget, horizon=4, **kw))
            rng = np.random.default_rng(ep)
            s = w.initial()
            for _ in range(max_steps):
                r = planner.search(s, w, sc, pr, rng=rng)
                sims += r.simulations_used
                calls += r.stats["wm_calls"]
                prior_calls += r.stats["prior_calls"]
                decisions += 1
                s = w.execute(s, r.action, rng)
                if all(s):
                    successes += 1
                    break
        out[name] = {"sims_per_decision": sims / decisions,
                     "wm_calls_per_decision": calls / decisions,
                     "prior_calls_per_decision": prior_calls / decisions,
                     "decisions_per_episode": decisions / episodes,
                     "success_rate": successes / episodes}
    return out


def measure(quick: bool = False) -> dict[str, Any]:
    """Planner throughput figures (see the module doc). ``quick``: small budgets, one repeat."""
    reps = 1 if quick else 3
    n_triv = 2000 if quick else 20000
    n_ens = 64 if quick else 512
    res: dict[str, Any] = {}
    res["planner_sims_per_s"] = _best_rate(lambda: _sims_trivial(n_triv), reps)
    # the same per second of this process's CPU time: steadier when other jobs share the cores
    res["planner_sims_per_cpu_s"] = _best_rate(lambda: _sims_trivial(n_triv), reps,
                                               time.process_time)
    res["planner_ensemble_transitions_per_s"] = _best_rate(lambda: _ensemble(n_ens, 16), reps)
    res["planner_ensemble_transitions_per_s_sequential"] = _best_rate(
        lambda: _ensemble(n_ens // 4, 1), reps)
    m = TrivialModel(num_actions=16, max_depth=20)
    res["reference_puct_sims_per_s"] = _best_rate(
        lambda: (reference_puct(m, 0, n_triv), n_triv)[1], reps)
    eff = extension_effects(episodes=2 if quick else 6, budget=100 if quick else 200)
    for name, d in eff.items():
        for k, v in d.items():
            res[f"ext_{name}_{k}"] = v
    res["planner_bench_config"] = {
        "trivial": {"num_actions": 16, "max_depth": 20, "horizon": 0, "preset": "full",
                    "num_simulations": n_triv},
        "ensemble": {"members": 5, "state_dim": 32, "hidden": 64, "num_actions": 16,
                     "horizon": 10, "batch_size": 16, "num_simulations": n_ens},
        "python": platform.python_version(), "cpus": os.cpu_count(), "quick": quick,
    }
    return res


if __name__ == "__main__":  # python -m uamcts.planner.benchmark [--quick]
    import json
    import sys

    print(json.dumps(measure(quick="--quick" in sys.argv), indent=1))
