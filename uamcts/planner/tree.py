"""The search tree: nodes indexed in creation order, every statistic in per-node rows.

The hot loop of the search works on plain Python lists (one row of A floats per expanded node),
because per-simulation numpy calls on rows of 16 numbers cost more than the arithmetic.
:meth:`Tree.to_arrays` gives the mctx-style view: numpy arrays ``[num_nodes]`` and
``[num_nodes, A]`` indexed by node id (the order in which nodes were created).

Edge (s, a) statistics: N (visits), W (sum of backed-up returns), Q = W / N, P (prior), U (the
combined uncertainty u(s, a) of Eq. 4, cached when the edge is created), R (shaped reward r' of
Eq. 1), p_success, terminal code (0 no, 1 terminal, 2 goal) and the child node id (-1: not
created yet). Node statistics: visit count N(s) (the expansion counts as the first visit), value
sum, Phi(s) and u_vlm(s) from the scorer, u_pi(s) from the prior, the phi used by Eq. 5, depth,
first parent and the action from it.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np

TERM_NONE, TERM_END, TERM_GOAL = 0, 1, 2


class Edges:
    """The A edges of one expanded node: one list of A entries per statistic."""

    __slots__ = ("qb", "x", "cpp", "n", "w", "child", "bias", "r", "reward", "p", "term",
                 "state", "phi", "uvlm", "u", "uwm", "legal", "prior", "q0")

    def __init__(self, state, p, uwm, phi, uvlm, reward, r, term, u, legal, prior, cpp):
        a = len(prior)
        self.n = [0] * a
        self.w = [0.0] * a
        self.child = [-1] * a
        self.state, self.p, self.uwm, self.phi, self.uvlm = state, p, uwm, phi, uvlm
        self.reward, self.r, self.term, self.u, self.legal = reward, r, term, u, legal
        self.prior, self.cpp = prior, cpp  # cpp = c_puct * P (may be shared, never written)
        self.x = cpp[:]
        self.bias = self.qb = None
        self.q0 = None  # per-edge values of unvisited edges (first_play "immediate"), else None


class Tree:
    """Growable arrays of a search tree (or DAG, with transpositions). Read-only for users.

    ``edges[n]`` is None until node n is expanded, then an :class:`Edges` with the rows
    ``n`` (N), ``w`` (W), ``prior`` (P), ``u`` (u of Eq. 4), ``uwm`` (its epistemic part,
    lambda_wm * u_wm), ``r`` (shaped reward r'), ``reward`` (task reward r), ``p``
    (p_success), ``term`` (TERM_* code), ``state`` / ``phi`` / ``uvlm`` (the imagined next
    state and its score), ``child`` (node id or -1), ``legal``, and the two rows the selection
    reads: ``qb`` = Q + the uncertainty term of Eq. 5 (``bias``) and ``x`` = c_puct*P/(1+N)
    (``cpp`` = c_puct * P; at the root it includes the Dirichlet noise, if any).
    """

    def __init__(self, num_actions: int):
        self.num_actions = int(num_actions)
        self.root = 0
        self.state: list[Any] = []
        self.key: list[Hashable | None] = []
        self.parent: list[int] = []
        self.parent_action: list[int] = []
        self.depth: list[int] = []
        self.phi: list[float] = []      # Phi(s), the scorer's progress
        self.u_vlm: list[float] = []    # the scorer's uncertainty at s
        self.terminal: list[int] = []   # TERM_* code
        self.visits: list[int] = []     # N(s)
        self.value_sum: list[float] = []
        self.edges: list[Edges | None] = []
        # set at expansion (0 before)
        self.u_pi: dict[int, float] = {}
        self.phi_used: dict[int, float] = {}   # the phi of Eq. 5 at this node
        self.u_node: dict[int, float] = {}     # mean u over the node's legal actions
        self.table: dict[Hashable, int] = {}   # key -> node (transpositions)

    def __len__(self) -> int:
        return len(self.state)

    @property
    def num_nodes(self) -> int:
        return len(self.state)

    def expanded(self, n: int) -> bool:
        return self.edges[n] is not None

    def add_node(self, state: Any, parent: int, action: int, depth: int, phi: float,
                 u_vlm: float, terminal: int, key: Hashable | None = None) -> int:
        n = len(self.state)
        self.state.append(state)
        self.key.append(key)
        self.parent.append(parent)
        self.parent_action.append(action)
        self.depth.append(depth)
        self.phi.append(phi)
        self.u_vlm.append(u_vlm)
        self.terminal.append(terminal)
        self.visits.append(0)
        self.value_sum.append(0.0)
        self.edges.append(None)
        if key is not None:
            self.table.setdefault(key, n)
        return n

    # -- read access ----------------------------------------------------------------------------
    def q(self, node: int) -> np.ndarray:
        """Q(s, a) of a node's actions (NaN where unvisited or not expanded)."""
        e = self.edges[node]
        if e is None:
            return np.full(self.num_actions, np.nan)
        n = np.asarray(e.n, dtype=np.float64)
        w = np.asarray(e.w, dtype=np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n > 0, w / np.maximum(n, 1), np.nan)

    def value(self, node: int) -> float:
        v = self.visits[node]
        return self.value_sum[node] / v if v else float("nan")

    def children(self, node: int) -> list[tuple[int, int]]:
        """(action, child id) of the children created so far."""
        e = self.edges[node]
        return [] if e is None else [(a, c) for a, c in enumerate(e.child) if c >= 0]

    def to_arrays(self) -> dict[str, np.ndarray]:
        """mctx-style arrays: ``[num_nodes]`` node fields, ``[num_nodes, A]`` edge fields."""
        nn, a = len(self.state), self.num_actions

        def edge(name, dtype, fill):
            out = np.full((nn, a), fill, dtype=dtype)
            for i, e in enumerate(self.edges):
                if e is not None:
                    out[i] = getattr(e, name)
            return out

        def node(d):
            return np.asarray([d.get(i, 0.0) for i in range(nn)], dtype=np.float64)

        n = edge("n", np.int64, 0)
        w = edge("w", np.float64, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            q = np.where(n > 0, w / np.maximum(n, 1), np.nan)
        return {
            "root": np.asarray(self.root),
            "parent": np.asarray(self.parent, dtype=np.int64),
            "parent_action": np.asarray(self.parent_action, dtype=np.int64),
            "depth": np.asarray(self.depth, dtype=np.int64),
            "node_visits": np.asarray(self.visits, dtype=np.int64),
            "node_values": np.asarray([self.value(i) for i in range(nn)], dtype=np.float64),
            "phi": np.asarray(self.phi, dtype=np.float64),
            "phi_used": node(self.phi_used),
            "u_vlm": np.asarray(self.u_vlm, dtype=np.float64),
            "u_pi": node(self.u_pi),
            "terminal": np.asarray(self.terminal, dtype=np.int8),
            "expanded": np.asarray([e is not None for e in self.edges], dtype=bool),
            "children_index": edge("child", np.int64, -1),
            "children_visits": n,
            "children_values": q,
            "children_prior": edge("prior", np.float64, 0.0),
            "children_uncertainty": edge("u", np.float64, 0.0),
            "children_rewards": edge("r", np.float64, 0.0),
            "children_p_success": edge("p", np.float64, 1.0),
            "children_terminal": edge("term", np.int8, 0),
            "children_legal": edge("legal", bool, True),
        }


__all__ = ["Tree", "Edges", "TERM_NONE", "TERM_END", "TERM_GOAL"]
