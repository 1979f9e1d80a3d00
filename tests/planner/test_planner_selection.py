"""The selection functions: Eq. 5 over a node's rows, min-max normalisation, the descent."""

from __future__ import annotations

import math

import numpy as np

from uamcts.planner import Planner, preset
from uamcts.planner.selection import (Q_SPAN_MIN, action_selection, final_action, most_visited,
                                      normalized_action, puct_action, secure_action, simulate)
from uamcts.planner.toy import FactWorld, TrivialModel
from uamcts.planner.tree import Edges
from uamcts.planner.ucb import hybrid_ucb, q_plus_bias, uncertainty_bias


def test_puct_action_is_the_argmax_of_the_hybrid_ucb():
    rng = np.random.default_rng(3)
    for _ in range(50):
        A = 6
        w, n = rng.normal(size=A), rng.integers(0, 5, size=A)
        prior = rng.dirichlet(np.ones(A))
        u = rng.random(A)
        phi, cp, rho_max, cu_max = 0.3, 1.25, 1.0, 0.5
        bias = uncertainty_bias(u.tolist(), u.tolist(), phi, cu_max, rho_max, False)
        qb = q_plus_bias(w.tolist(), n.tolist(), bias, 0.0)
        x = [cp * p / (1 + c) for p, c in zip(prior, n)]
        N = int(n.sum()) + 1
        q = np.where(n > 0, w / np.maximum(n, 1), 0.0)
        ref = hybrid_ucb(q, prior, N, n, u, phi, cp, rho_max, cu_max)
        assert puct_action(qb, x, math.sqrt(N), [0.0, 0.0]) == int(np.argmax(ref))


def test_ties_go_to_the_lowest_index_and_illegal_actions_are_never_chosen():
    assert puct_action([0.0, 0.0, 0.0], [0.1, 0.1, 0.1], 1.0, []) == 0
    qb = q_plus_bias([0.0] * 3, [0] * 3, [0.0] * 3, 0.0, legal=[False, True, True])
    assert qb[0] == float("-inf")
    assert puct_action(qb, [9.0, 0.1, 0.1], 1.0, []) == 1


def test_normalized_action_rescales_q_by_the_bounds():
    qb, x = [0.02, 0.01], [0.0, 0.05]
    # raw: the exploration bonus 0.05 outweighs a Q gap of 0.01
    assert puct_action(qb, x, 1.0, [0.01, 0.02]) == 1
    # rescaled by the bounds the gap is 1.0: Q decides
    assert normalized_action(qb, x, 1.0, [0.01, 0.02]) == 0
    # with no spread yet the plain rule applies
    assert normalized_action(qb, x, 1.0, [0.0, Q_SPAN_MIN / 2]) == 1


def test_action_selection_follows_the_config_switch():
    assert action_selection(False) is puct_action
    assert action_selection(True) is normalized_action


def _edges(n, q, legal=None):
    A = len(n)
    e = Edges([None] * A, [1.0] * A, [0.0] * A, [0.0] * A, [0.0] * A, [0.0] * A, [0.0] * A,
              [0] * A, [0.0] * A, legal, [1.0 / A] * A, [0.1] * A)
    e.n = list(n)
    e.w = [qa * na for qa, na in zip(q, n)]
    e.qb = list(q)
    return e


def test_final_action_rules():
    e = _edges([5, 3, 5], [0.1, 0.9, 0.2])
    assert most_visited(e) == 0                       # tie on visits: lowest index
    assert final_action(e, "visits", 0.25) == 0
    assert final_action(e, "secure", 0.25) == secure_action(e, 0.25) == 1
    assert most_visited(_edges([5, 3, 5], [0, 0, 0], legal=[False, True, True])) == 2


def test_simulate_walks_to_a_new_leaf_and_adds_it():
    m = TrivialModel(num_actions=4, max_depth=5)
    r = Planner(preset("wm", num_simulations=3, horizon=0)).search(0, m, rng=0)
    t = r.tree
    before = t.num_nodes
    path, leaf, cyc = simulate(t, t.depth[t.root] + 64, puct_action, [0.0, 0.0], None, False,
                               0.0, None)
    assert not cyc and t.edges[leaf] is None and leaf == before  # the new node is the leaf
    assert path[0][2] == t.root and len(path) == t.depth[leaf]
    for (e, a, node), nxt in zip(path, [p[2] for p in path[1:]] + [leaf]):
        assert e is t.edges[node] and e.child[a] == nxt


def test_simulate_with_virtual_loss_counts_pending_visits():
    m = TrivialModel(num_actions=4, max_depth=5)
    t = Planner(preset("wm", num_simulations=8, horizon=0)).search(0, m, rng=0).tree
    root_e = t.edges[t.root]
    n0, w0, v0 = list(root_e.n), list(root_e.w), t.visits[t.root]
    path, _, _ = simulate(t, 64, puct_action, [0.0, 0.0], None, False, 1.0, None)
    a = path[0][1]
    assert root_e.n[a] == n0[a] + 1 and root_e.w[a] == w0[a] - 1.0
    assert t.visits[t.root] == v0 + 1


def test_simulate_stops_on_a_cycle_with_transpositions():
    w = FactWorld(n=3, ordered=3)
    t = Planner(preset("full", num_simulations=4, horizon=0, transpositions=True)).search(
        w.initial(), w, w.scorer(), w.prior(), rng=0).tree
    e = t.edges[t.root]
    # action 1 is infeasible from the start (fact 0 missing): the state stays, a cycle
    e.qb = [-1.0] * len(e.qb)
    e.qb[1] = 10.0
    path, leaf, cyc = simulate(t, 64, puct_action, [0.0, 0.0], lambda s: s, True, 0.0, None)
    assert cyc and leaf == t.root and len(path) == 1 and path[0][1] == 1

