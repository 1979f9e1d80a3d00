"""The backup: feasibility-weighted returns carried up a path, statistics and selection rows."""

from __future__ import annotations

import math

import pytest

from uamcts.planner.backup import backward, edge_return
from uamcts.planner.tree import Edges, Tree


def _chain(rewards, ps, cpp=0.5):
    """A path root -> ... -> leaf of single-action nodes with the given r' and p_success."""
    t = Tree(1)
    n = t.add_node("s0", -1, -1, 0, 0.0, 0.0, 0)
    path = []
    for i, (r, p) in enumerate(zip(rewards, ps)):
        e = Edges([f"s{i + 1}"], [p], [0.0], [0.0], [0.0], [r], [r], [0], [0.0], None, [1.0],
                  [cpp])
        e.bias, e.qb = [0.25], [0.25]
        t.edges[n] = e
        c = t.add_node(f"s{i + 1}", n, 0, i + 1, 0.0, 0.0, 0)
        e.child[0] = c
        path.append((e, 0, n))
        n = c
    return t, path, n


def test_edge_return_weights_by_feasibility():
    assert edge_return(2.0, 1.0, 1.0, 0.5, 3.0) == 1.0 + 0.5 * 2.0
    assert edge_return(2.0, 1.0, 0.8, 0.5, 3.0) == pytest.approx(0.8 * 2.0 - 0.2 * 3.0)
    assert edge_return(0.0, 0.0, 0.0, 0.9, 1.0) == -1.0


def test_backward_carries_the_feasibility_weighted_return_to_the_root():
    rewards, ps, gamma, pen = [0.1, 0.2, 0.3], [1.0, 0.5, 0.9], 0.9, 2.0
    t, path, leaf = _chain(rewards, ps)
    g_leaf = 0.7
    backward(t, path, leaf, False, g_leaf, gamma, pen, False, 0.0, None)
    g = g_leaf
    expected = []
    for r, p in zip(reversed(rewards), reversed(ps)):
        g = p * (r + gamma * g) - (1 - p) * pen
        expected.append(g)
    expected.reverse()
    for (e, a, node), want in zip(path, expected):
        assert e.n[a] == 1 and e.w[a] == pytest.approx(want)
        assert t.visits[node] == 1 and t.value_sum[node] == pytest.approx(want)
        assert e.qb[a] == pytest.approx(want + 0.25)          # Q + the bias row
        assert e.x[a] == pytest.approx(0.5 / 2)               # c_puct * P / (1 + N)
    assert t.visits[leaf] == 1 and t.value_sum[leaf] == g_leaf


def test_ignore_feasibility_treats_p_as_one():
    t, path, leaf = _chain([0.1, 0.2], [0.3, 0.3])
    backward(t, path, leaf, False, 0.0, 1.0, 5.0, True, 0.0, None)
    assert path[0][0].w[0] == pytest.approx(0.3)


def test_backward_undoes_a_virtual_loss():
    t, path, leaf = _chain([0.1], [1.0])
    e = path[0][0]
    e.n[0], e.w[0] = 1, -1.0   # the descent's pending visit
    t.visits[path[0][2]] = 1
    backward(t, path, leaf, False, 0.5, 1.0, 0.0, False, 1.0, None)
    assert e.n[0] == 1 and e.w[0] == pytest.approx(0.6) and t.visits[path[0][2]] == 1


def test_a_cycle_leaf_is_not_counted_twice_and_bounds_widen():
    t, path, leaf = _chain([0.1, 0.2], [1.0, 1.0])
    bounds = [math.inf, -math.inf]
    backward(t, path, leaf, True, 1.0, 1.0, 0.0, False, 0.0, bounds)
    assert t.visits[leaf] == 0
    qbs = [e.qb[0] for e, _, _ in path]
    assert bounds == [min(qbs), max(qbs)]
