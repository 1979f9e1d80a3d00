"""Selection: the child chosen at a node (Eq. 5), the descent from the root to a leaf, and the
root action a search returns.

A node's rows ``qb`` (Q + Eq. 5's uncertainty term) and ``x`` (c_puct * P / (1 + N)) are kept up
to date by the expansion and the backup (:mod:`uamcts.planner.ucb`), so a selection is one pass
over them: ``argmax_a qb[a] + sqrt(N(s)) * x[a]``, ties to the lowest index.

The action selection functions share one signature, ``(qb, x, sqrt_n, bounds) -> action``, and
:func:`action_selection` picks one from the config. ``bounds`` is the search's ``[min, max]`` of
the ``qb`` values backed up so far (MuZero's min-max statistics, ``normalize_q``), updated in place
by :func:`uamcts.planner.backup.backward`; the plain rule ignores it.
"""

from __future__ import annotations

import math
from typing import Callable

from uamcts.planner.tree import Edges, Tree

#: normalize_q: below this spread of backed-up Q values the raw values are used (nothing to
#: rescale yet: one value, or siblings that all agree)
Q_SPAN_MIN = 1e-6

ActionSelection = Callable[[list, list, float, list], int]


def puct_action(qb: list[float], x: list[float], sqrt_n: float, bounds: list[float]) -> int:
    """Eq. 5: ``argmax qb + sqrt(N(s)) * x`` (ties: the lowest index); ``bounds`` unused."""
    sc = [q + sqrt_n * v for q, v in zip(qb, x)]
    return sc.index(max(sc))


def normalized_action(qb: list[float], x: list[float], sqrt_n: float,
                      bounds: list[float]) -> int:
    """Eq. 5 with ``qb`` rescaled to [0, 1] by ``bounds = [lo, hi]``: ``argmax (qb - lo) / (hi -
    lo) + sqrt(N(s)) * x``; the plain rule while ``hi - lo`` is at most :data:`Q_SPAN_MIN`."""
    lo, hi = bounds
    if hi - lo > Q_SPAN_MIN:
        inv = 1.0 / (hi - lo)
        sc = [(q - lo) * inv + sqrt_n * v for q, v in zip(qb, x)]
    else:
        sc = [q + sqrt_n * v for q, v in zip(qb, x)]
    return sc.index(max(sc))


def action_selection(normalize_q: bool) -> ActionSelection:
    """The action selection of a config: :func:`normalized_action` with ``normalize_q``, else
    :func:`puct_action`."""
    return normalized_action if normalize_q else puct_action


def simulate(t: Tree, max_depth: int, select: ActionSelection, bounds: list[float],
             key: Callable | None, transpositions: bool, virtual_loss: float,
             refresh: Callable[[Tree, int], None] | None) -> tuple[list, int, bool]:
    """One descent from ``t.root`` by ``select`` until the chosen edge leads to a node that is
    not expanded, is terminal, lies at ``max_depth`` or (with ``transpositions``) closes a
    cycle. Returns ``(path, leaf, cycle)``, ``path`` the (edges, action, node) triples taken.

    New children are added to the tree on the way (``key``: the state key function, or None when
    nodes need no key; with ``transpositions`` a child whose key is known is that node).
    ``virtual_loss`` > 0 gives every edge on the way a pending visit worth -virtual_loss (undone
    by the backup). ``refresh(t, node)``, if given, runs before each selection at ``node`` (the
    adaptive phi's update of the node's rows). The plain rule (``select`` is
    :func:`puct_action`) runs inline, the same arithmetic without a call per level."""
    visits, edges, terminal, depth = t.visits, t.edges, t.terminal, t.depth
    sqrt = math.sqrt
    plain = select is puct_action
    node = t.root
    path = []
    onpath = {node} if transpositions else None
    e = edges[node]
    while e is not None and depth[node] < max_depth:
        if refresh is not None:
            refresh(t, node)
        if plain:
            sq = sqrt(visits[node])
            sc = [q + sq * v for q, v in zip(e.qb, e.x)]
            a = sc.index(max(sc))
        else:
            a = select(e.qb, e.x, sqrt(visits[node]), bounds)
        path.append((e, a, node))
        c = e.child[a]
        if c < 0:
            s = e.state[a]
            k = key(s) if key is not None else None
            c = t.table.get(k, -1) if transpositions else -1
            if c < 0:
                c = t.add_node(s, node, a, depth[node] + 1, e.phi[a], e.uvlm[a], e.term[a], k)
            e.child[a] = c
        if virtual_loss:
            en = e.n
            en[a] += 1
            e.w[a] -= virtual_loss
            e.qb[a] = e.w[a] / en[a] + e.bias[a]
            e.x[a] = e.cpp[a] / (1 + en[a])
            visits[node] += 1
        if transpositions:
            if c in onpath:
                return path, c, True
            onpath.add(c)
        node = c
        if terminal[c]:
            break
        e = edges[c]
    return path, node, False


# -- the root action a search returns ----------------------------------------------------------
def most_visited(e: Edges) -> int:
    """The legal root action with the most visits (ties: the lowest index)."""
    n, legal = e.n, e.legal
    return max((a for a in range(len(n)) if legal is None or legal[a]), key=lambda a: (n[a], -a))


def secure_action(e: Edges, c: float) -> int:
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
    return best if best >= 0 else most_visited(e)


def final_action(e: Edges, rule: str, c: float) -> int:
    """The root action a search returns, by ``PlannerConfig.final_action``: "secure"
    (:func:`secure_action` with width ``c``) or "visits" (:func:`most_visited`)."""
    return secure_action(e, c) if rule == "secure" else most_visited(e)


__all__ = ["Q_SPAN_MIN", "puct_action", "normalized_action", "action_selection", "simulate",
           "most_visited", "secure_action", "final_action"]
