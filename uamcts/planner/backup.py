"""The backup: a leaf's value carried to the root along the path of one simulation.

Every edge (s, a) on the way, from the leaf up, turns the return g below it into the return of
the edge, weighted by its feasibility (``feasibility`` "expected" or "sample"; "ignore": p = 1):

    g <- p * (r' + gamma * g) - (1 - p) * violation_penalty

and adds it to its statistics: N(s, a) += 1, W(s, a) += g, N(s) += 1, value_sum(s) += g, with the
two rows the selection reads brought up to date (``qb`` = W / N + Eq. 5's uncertainty term and
``x`` = c_puct * P / (1 + N)).
"""

from __future__ import annotations

from uamcts.planner.tree import Tree


def edge_return(g: float, r: float, p: float, gamma: float, penalty: float) -> float:
    """The return of an edge with shaped reward ``r``, success probability ``p`` and return ``g``
    below it: ``p * (r + gamma * g) - (1 - p) * penalty`` (``r + gamma * g`` when p is 1)."""
    if p == 1.0:
        return r + gamma * g
    return p * (r + gamma * g) - (1.0 - p) * penalty


def backward(t: Tree, path: list, leaf: int, cycle: bool, g: float, gamma: float,
             penalty: float, ignore_p: bool, virtual_loss: float, bounds: list[float] | None
             ) -> None:
    """Back ``g``, the value of ``leaf``, up ``path`` (the (edges, action, node) triples of
    :func:`uamcts.planner.selection.simulate`), by :func:`edge_return` at every edge.

    The leaf counts the visit too, unless the descent ended by closing a ``cycle`` (the leaf is a
    node on the path, which gets its visit there). With ``virtual_loss`` the descent already
    counted the visits and took ``virtual_loss`` from W: the backup gives it back. ``bounds``
    (``normalize_q``: the search's ``[min, max]`` of backed-up ``qb``) is widened in place; None
    when nothing reads it."""
    visits, value_sum = t.visits, t.value_sum
    if not cycle:
        visits[leaf] += 1
        value_sum[leaf] += g
    for e, a, node in reversed(path):
        p = 1.0 if ignore_p else e.p[a]
        if p == 1.0:
            g = e.r[a] + gamma * g
        else:
            g = p * (e.r[a] + gamma * g) - (1.0 - p) * penalty
        ew = e.w
        if virtual_loss:
            w = ew[a] + (g + virtual_loss)
            c = e.n[a]
        else:
            en = e.n
            c = en[a] + 1
            en[a] = c
            w = ew[a] + g
            visits[node] += 1
            e.x[a] = e.cpp[a] / (1 + c)
        ew[a] = w
        qb = w / c + e.bias[a]
        e.qb[a] = qb
        if bounds is not None:
            if qb < bounds[0]:
                bounds[0] = qb
            if qb > bounds[1]:
                bounds[1] = qb
        value_sum[node] += g


__all__ = ["edge_return", "backward"]
