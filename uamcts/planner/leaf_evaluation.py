"""Leaf evaluation: the value of every leaf a batch of descents reached, with the new leaves
expanded and rolled out.

- :func:`evaluate_new`: the new leaves of a batch expanded and rolled out together (each once,
  however many descents reached it).
- :func:`leaf_value`: the value one descent backs up when its leaf was not expanded now (then
  it is the rollout return): 0 at a terminal node; at a node closing a cycle, its mean value so
  far (q_init if unvisited); at a node at ``max_depth`` or expanded by another descent of the
  batch, its mean value so far, or the bootstrap alpha * Phi(s) when it has none. It is read
  when that descent's backup starts, after the backups of the batch's earlier descents.
- :func:`rollout`: Eq. 2's return of horizon H from a batch of nodes in the world model, with the
  p_success weighting of ``feasibility`` (see :mod:`uamcts.planner.shaping`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from uamcts.planner.imagination import Imagination
from uamcts.planner.tree import Tree


def evaluate_new(t: Tree, descents: list[tuple[list, int, bool]], max_depth: int,
                 expand: Callable[[Tree, list[int]], None],
                 rollout: Callable[[Tree, list[int]], list[float]] | None,
                 alpha: float) -> dict[int, float]:
    """Expand and roll out the new nodes among the leaves of ``descents`` ((path, leaf, closes a
    cycle) triples of :func:`uamcts.planner.selection.simulate`, one per descent of a batch): not
    expanded, not terminal, below ``max_depth``, each once however many
    descents reached it, all in one ``expand(t, nodes)`` and one ``rollout(t, nodes)`` (None:
    horizon 0, the bootstrap alpha * Phi(s) of :func:`rollout`). Returns {node: return}."""
    edges, terminal, depth = t.edges, t.terminal, t.depth
    if len(descents) == 1:
        _, node, cyc = descents[0]
        if cyc or edges[node] is not None or terminal[node] or depth[node] >= max_depth:
            return {}
        new = [node]
        expand(t, new)
        if rollout is None:
            return {node: alpha * t.phi[node] if alpha else 0.0}
        return {node: rollout(t, new)[0]}
    else:
        new = []
        seen = set()
        for _, node, cyc in descents:
            if (not cyc and edges[node] is None and not terminal[node]
                    and depth[node] < max_depth and node not in seen):
                seen.add(node)
                new.append(node)
        if not new:
            return {}
    expand(t, new)
    if rollout is None:
        return {n: alpha * t.phi[n] if alpha else 0.0 for n in new}
    return dict(zip(new, rollout(t, new)))


def leaf_value(t: Tree, leaf: int, cycle: bool, alpha: float, q_init: float,
               bootstrap_unexpanded: bool) -> float:
    """The value a descent that ended at ``leaf`` backs up when :func:`evaluate_new` did not
    just expand it, read when its backup starts (after the backups of the batch's earlier
    descents): its mean value so far when it closes a ``cycle`` (q_init if unvisited); 0 at a
    terminal node; else (at ``max_depth``, or expanded by another descent of the batch) its mean
    value so far, or the bootstrap alpha * Phi(s) when it has none. ``bootstrap_unexpanded``: a
    node at ``max_depth`` that is not expanded is valued by its bootstrap every time (not by the
    mean of its earlier values, the same number up to rounding)."""
    if cycle:
        v = t.visits[leaf]
        return t.value_sum[leaf] / v if v else q_init
    if t.terminal[leaf]:
        return 0.0
    v = t.visits[leaf]
    if v and not (bootstrap_unexpanded and t.edges[leaf] is None):
        return t.value_sum[leaf] / v
    return alpha * t.phi[leaf]


def rollout(im: Imagination, cfg, rng: np.random.Generator, stats: dict[str, int],
            use_scorer: bool, use_prior: bool, shaping_gamma: float, t: Tree, nodes: list[int]
            ) -> list[float]:
    """Eq. 2's return G of a rollout of horizon ``cfg.horizon`` from each of ``nodes``, all
    stepped together (H = 0: the bootstrap alpha * Phi(s)). The search binds the arguments
    before ``t`` once (``functools.partial``)."""
    alpha, H = cfg.alpha, cfg.horizon
    if H == 0:
        return [alpha * t.phi[n] for n in nodes] if alpha else [0.0] * len(nodes)
    A, gamma, beta, pen = im.A, cfg.gamma, cfg.beta, cfg.violation_penalty
    sg = shaping_gamma
    mode = cfg.feasibility
    zero_term = cfg.terminal_potential == "zero"
    k = len(nodes)
    states = [t.state[n] for n in nodes]
    phis = [t.phi[n] for n in nodes]
    alive = list(range(k))        # indices into the batch still running
    disc = [1.0] * k
    g = [0.0] * k
    need_phi_each = use_scorer and beta != 0.0
    sample_prior = cfg.rollout_policy == "prior" and use_prior
    feasible = cfg.rollout_policy == "feasible"
    for step in range(H):
        m = len(alive)
        if sample_prior:
            pri = im.priors(states)
            u01 = rng.random(m)
            acts = np.array([min(int(np.searchsorted(np.cumsum(P), u01[j], side="right")),
                                 A - 1) for j, (P, _) in enumerate(pri)], dtype=np.int64)
        elif feasible:
            acts = im.feasible_actions(states, rng)
        else:
            acts = rng.integers(0, A, size=m)
        ns, ps, rs, codes = im.rollout_step(states, acts)
        last = step == H - 1
        if need_phi_each or (last and alpha != 0.0 and use_scorer):
            pn, _ = im.score(ns)
        else:
            pn = [0.0] * m
        if mode == "sample":
            fail = (rng.random(m) >= np.asarray(ps)).tolist()
        nxt_alive, nxt_states, nxt_phis = [], [], []
        for j in range(m):
            i = alive[j]
            f = 0.0 if (zero_term and codes[j]) else pn[j]
            rsh = rs[j] + beta * (sg * f - phis[j]) if beta != 0.0 else rs[j]
            p = ps[j]
            if mode == "expected":
                g[i] += disc[i] * (p * rsh - (1.0 - p) * pen)
                disc[i] *= gamma * p
            elif mode == "sample" and fail[j]:
                g[i] -= disc[i] * pen
                continue
            else:
                g[i] += disc[i] * rsh
                disc[i] *= gamma
            if codes[j]:
                continue
            if last:
                g[i] += disc[i] * alpha * f
                continue
            nxt_alive.append(i)
            nxt_states.append(ns[j])
            nxt_phis.append(f)
        stats["rollout_steps"] += m
        alive, states, phis = nxt_alive, nxt_states, nxt_phis
        if not alive:
            break
    return g


__all__ = ["evaluate_new", "leaf_value", "rollout"]
