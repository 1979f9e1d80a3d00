"""Stopping rules of the adaptive stop (``adaptive_stop``): when a search may end before its
budget is spent without changing (``decided``) or while already holding (``goal``) its answer.

- :func:`decided`: the most visited root action cannot be overtaken with the simulations left
  (n1 - n2 > left), so the full budget would return the same action.
- :func:`goal`: the most visited line from the root reaches a goal with a product of
  p_success of at least the threshold.
- with ``final_action="secure"`` either only counts when the most visited root action is also
  the secure one (:func:`leaders_agree`).

:func:`stopping_rule` returns the rule of a config as one function ``(t, used, k, budget) ->
reason or None``, called after each batch of ``k`` simulations (None: no adaptive stop).
"""

from __future__ import annotations

from typing import Callable

from uamcts.planner.selection import most_visited, secure_action
from uamcts.planner.tree import TERM_GOAL, Edges, Tree

StoppingRule = Callable[[Tree, int, int, int], "str | None"]


def top_two(row: list[int]) -> tuple[int, int]:
    """The largest and the second largest visit counts of a row (-1 for a missing second)."""
    n1 = n2 = -1
    for x in row:
        if x > n1:
            n1, n2 = x, n1
        elif x > n2:
            n2 = x
    return n1, n2


def decided(row: list[int], left: int) -> bool:
    """The leader of the visit counts ``row`` cannot be overtaken in ``left`` more simulations."""
    n1, n2 = top_two(row)
    return n1 - n2 > left


def goal(t: Tree, threshold: float) -> bool:
    """Does the most visited line from the root reach the goal with a product of p_success
    >= ``threshold``?"""
    node, conf, seen = t.root, 1.0, set()
    while t.edges[node] is not None and node not in seen:
        seen.add(node)
        e = t.edges[node]
        a = e.n.index(max(e.n))
        if e.n[a] == 0:
            return False
        conf *= e.p[a]
        if conf < threshold:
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


def leaders_agree(e: Edges, c: float) -> bool:
    """The adaptive stop's extra condition under ``final_action="secure"``: a decision is only
    final when the most visited action is also the secure one (otherwise the visits left could
    still change which one that is, so the search goes on)."""
    return most_visited(e) == secure_action(e, c)


def stopping_rule(adaptive_stop: bool, *, check_every: int, goal_confidence: float,
                  min_visits: int, secure_c: float | None) -> StoppingRule | None:
    """The stop test after each batch: ``rule(t, used, k, budget)`` -> "decided", "goal" or None
    (go on), ``used`` the simulations run so far, ``k`` those of the last batch. ``decided`` is
    tested after every batch; ``goal`` (off with ``goal_confidence`` 0) when the batch crossed a
    multiple of ``check_every`` and the leader has ``min_visits``. ``secure_c``: the width of
    the secure rule when ``final_action="secure"``, else None. None without ``adaptive_stop``."""
    if not adaptive_stop:
        return None

    def rule(t: Tree, used: int, k: int, budget: int) -> str | None:
        if used >= budget:
            return None
        root_e = t.edges[t.root]
        n1, n2 = top_two(root_e.n)
        if n1 - n2 > budget - used and (secure_c is None or leaders_agree(root_e, secure_c)):
            return "decided"
        if (used % check_every < k and goal_confidence > 0.0 and n1 >= min_visits
                and goal(t, goal_confidence)
                and (secure_c is None or leaders_agree(root_e, secure_c))):
            return "goal"
        return None

    return rule


__all__ = ["top_two", "decided", "goal", "leaders_agree", "stopping_rule"]
