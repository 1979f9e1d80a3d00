"""The adaptive stop's rules: decided, goal, and the secure rule's agreement."""

from __future__ import annotations

from uamcts.planner import Planner, preset
from uamcts.planner.stopping import decided, goal, leaders_agree, stopping_rule, top_two
from uamcts.planner.toy import FactWorld
from uamcts.planner.tree import TERM_GOAL, Edges, Tree


def test_top_two_and_decided():
    assert top_two([3, 9, 4, 9]) == (9, 9)
    assert top_two([5]) == (5, -1)
    assert decided([10, 4, 1], 5)          # 6 ahead, 5 left: cannot be overtaken
    assert not decided([10, 4, 1], 6)      # 6 left: a tie is still possible


def _goal_line(p, term=TERM_GOAL):
    t = Tree(2)
    t.add_node("s", -1, -1, 0, 0.0, 0.0, 0)
    e = Edges(["g", "x"], [p, 1.0], [0.0] * 2, [0.0] * 2, [0.0] * 2, [1.0, 0.0], [1.0, 0.0],
              [term, 0], [0.0] * 2, None, [0.5, 0.5], [0.5, 0.5])
    e.n = [3, 1]
    t.edges[0] = e
    return t


def test_goal_needs_the_confidence_of_the_most_visited_line():
    assert goal(_goal_line(0.95), 0.9)
    assert not goal(_goal_line(0.85), 0.9)
    assert not goal(_goal_line(0.95, term=1), 0.9)   # terminal but not the goal


def test_stopping_rule_off_without_adaptive_stop():
    assert stopping_rule(False, check_every=8, goal_confidence=0.9, min_visits=8,
                         secure_c=None) is None


def test_stopping_rule_reports_decided_and_goal():
    t = _goal_line(0.95)
    rule = stopping_rule(True, check_every=4, goal_confidence=0.9, min_visits=2, secure_c=None)
    assert rule(t, 4, 1, 100) == "goal"        # 4 % 4 == 0: the goal test runs
    assert rule(t, 5, 1, 100) is None          # not a check step, and 3 - 1 < 95 left
    assert rule(t, 99, 1, 100) == "decided"    # 2 ahead, 1 left
    assert rule(t, 100, 1, 100) is None        # the budget is spent: nothing to stop
    off = stopping_rule(True, check_every=4, goal_confidence=0.0, min_visits=2, secure_c=None)
    assert off(t, 4, 1, 100) is None


def test_secure_rule_waits_for_the_leaders_to_agree():
    t = _goal_line(0.95)
    e = t.edges[0]
    e.qb = [0.0, 1.0]            # the less visited action has the far better bound
    assert not leaders_agree(e, 0.0)
    rule = stopping_rule(True, check_every=1, goal_confidence=0.9, min_visits=1, secure_c=0.0)
    assert rule(t, 99, 1, 100) is None
    e.qb = [1.0, 0.0]
    assert leaders_agree(e, 0.0) and rule(t, 99, 1, 100) == "decided"


def test_the_search_stops_by_its_rule():
    w = FactWorld(n=3, ordered=2)
    r = Planner(preset("full", num_simulations=400, horizon=2, adaptive_stop=True)).search(
        w.initial(), w, w.scorer(), w.prior(), rng=0)
    assert r.stop_reason in ("decided", "goal") and r.simulations_used < 400
