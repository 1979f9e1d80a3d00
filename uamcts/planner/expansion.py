"""Expansion: a node's edges made from one batched look at all its actions, and the phi of Eq. 5.

Per expanded node: the prior P(a|s) and u_pi(s); ``world_model.step`` on (s, a) for every legal
a -> s'_a, p_success, u_wm; the scorer on every s'_a -> Phi(s'_a), u_vlm; the task's reward and
termination. Per edge it caches the shaped reward r' (Eq. 1) and u(s, a) (Eq. 4), and the two
rows the selection reads (``qb``, ``x``; :mod:`uamcts.planner.ucb`).

:class:`Expansion` holds what one search's expansions share: the config's constants, the phi
rule and the running mean of u that the adaptive phi reads.
"""

from __future__ import annotations

import numpy as np

from uamcts.planner.imagination import Imagination
from uamcts.planner.protocols import ProtocolError
from uamcts.planner.tree import TERM_END, Edges, Tree
from uamcts.planner.ucb import adaptive_phi, q_plus_bias, uncertainty_bias


class Expansion:
    """The expansions of one search over ``im`` (the models), with the constants of ``cfg``.

    ``legal`` is the root's mask (applied when the root is expanded), ``legal_mask`` the task's
    mask function (every node) or None, ``u_task`` the task's weighted uncertainty added to
    every edge's u."""

    def __init__(self, cfg, A: int, im: Imagination, *, use_scorer: bool, legal, legal_mask,
                 u_task: float, stats: dict[str, int]):
        self.cfg, self.A, self.im = cfg, A, im
        self.use_scorer, self.legal, self.legal_mask = use_scorer, legal, legal_mask
        self.u_task, self.stats = u_task, stats
        self.uniform = im.uniform  # the same list: expansions tell a uniform prior by identity
        self.arange = im.arange
        self.uniform_x = [cfg.c_puct / A] * A
        self.zeros_float = [0.0] * A  # shared, never written
        # Eq. 1's discount inside the shaping term (docs/planner.md, "shaping_gamma")
        self.shaping_gamma = cfg.gamma if cfg.shaping_gamma is None else cfg.shaping_gamma
        self.split = cfg.split_uncertainty
        self.first_play = cfg.first_play == "immediate"
        self.u_sum = 0.0
        self.u_count = 0
        self.memo = False
        if isinstance(cfg.phi, str):
            self.phi_mode = cfg.phi
            self.phi_fixed = 0.0
        else:
            self.phi_mode = "fixed"
            self.phi_fixed = float(cfg.phi)

    # -- the phi of Eq. 5 at a node and the rows that depend on it --------------------------------
    def node_phi(self, t: Tree, n: int) -> float:
        """phi at node ``n``: fixed, Phi(s) ("node"), or Phi(s) corrected by the node's mean u
        against the running mean over the search's edges ("adaptive")."""
        if self.phi_mode == "fixed":
            return self.phi_fixed
        if self.phi_mode == "node":
            return t.phi[n]
        um = self.u_sum / self.u_count if self.u_count else 0.0
        return adaptive_phi(t.phi[n], t.u_node[n], um, self.cfg.adaptive_gain)

    def set_bias(self, t: Tree, n: int, phi: float) -> None:
        """Node ``n``'s uncertainty term at ``phi`` and its ``qb`` row from its statistics."""
        cfg = self.cfg
        e = t.edges[n]
        t.phi_used[n] = phi
        e.bias = bias = uncertainty_bias(e.u, e.uwm, phi, cfg.c_u_max, cfg.rho_max, self.split)
        e.qb = q_plus_bias(e.w, e.n, bias, cfg.q_init, e.q0, e.legal)

    def refresh(self, t: Tree, n: int) -> None:
        """phi="adaptive": recompute node ``n``'s rows when its phi moved by more than 1e-3."""
        ph = self.node_phi(t, n)
        if abs(ph - t.phi_used[n]) > 1e-3:
            self.set_bias(t, n, ph)

    def first_play_values(self, e: Edges) -> list[float]:
        """``first_play="immediate"``: an unvisited edge is worth q_init plus what its expansion
        already knows of its return (Eq. 2's first step): p * r' - (1 - p) * violation_penalty
        with ``feasibility`` "expected" or "sample", r' with "ignore"."""
        qi = self.cfg.q_init
        if self.cfg.feasibility == "ignore":
            return [qi + r for r in e.r]
        pen = self.cfg.violation_penalty
        return [qi + p * r - (1.0 - p) * pen for p, r in zip(e.p, e.r)]

    # -- expansion of nodes -----------------------------------------------------------------------
    def expand(self, t: Tree, nodes: list[int]) -> None:
        """Expand ``nodes`` (not expanded yet) with one batched call per model.

        With ``self.memo`` set, a single node reads every action of its state as one memoised
        :meth:`Imagination.imagine_all` (with ``cache`` on, a state expanded before is read
        back); else (several nodes, or ``memo`` unset) one ``step`` of all their legal actions,
        one ``score`` and one ``outcomes``. The driver sets ``memo`` for its simulations when
        it evaluates one leaf at a time in a tree with a fixed or node phi and the task has no
        mask (the root's expansion, which applies the root mask, comes before)."""
        A = self.A
        im = self.im
        nb = len(nodes)
        if self.memo and nb == 1:
            n = nodes[0]
            s = t.state[n]
            P, upi = im.priors([s])[0] if im.use_prior else (self.uniform, 0.0)
            ns, ps, uw, rs, codes = im.imagine_all(s)
            phs, uvs = im.score(ns) if self.use_scorer else (self.zeros_float, self.zeros_float)
            self.stats["expansions"] += 1
            self.add_edges(t, n, P, upi, ns, ps, uw, phs, uvs, rs, codes, None, A)
            return
        states = [t.state[n] for n in nodes]
        pri = im.priors(states)
        masks = None
        if self.legal_mask is not None:
            m = np.asarray(self.legal_mask(states), dtype=bool)
            if m.shape != (nb, A):
                raise ProtocolError(f"task.legal_mask returned shape {m.shape}, expected "
                                    f"({nb}, {A})")
            masks = m.copy()
        if self.legal is not None and t.root in nodes:
            if masks is None:
                masks = np.ones((nb, A), dtype=bool)
            masks[nodes.index(t.root)] &= self.legal
        if masks is not None:
            for i in range(nb):
                if not masks[i].any():
                    masks[i] = True  # nothing legal: let the world model judge every action
            if masks.all():
                masks = None
        if masks is not None:
            sb = [s for i, s in enumerate(states) for a in range(A) if masks[i, a]]
            ab = np.nonzero(masks)[1].astype(np.int64)
            counts = masks.sum(axis=1).tolist()
        else:
            sb = states * A if nb == 1 else [s for s in states for _ in range(A)]
            ab = self.arange if nb == 1 else np.tile(self.arange, nb)
            counts = None
        ns, ps, uw = im.step(sb, ab)
        phs, uvs = im.score(ns)
        rs, codes = im.outcomes(sb, ab, ns)
        self.stats["expansions"] += nb
        off = 0
        for i, n in enumerate(nodes):
            P, upi = pri[i]
            if masks is not None and counts[i] < A:
                c = counts[i]
                mk = masks[i].tolist()
                idx = [a for a in range(A) if mk[a]]
                P = renormalised(P, mk)
                rows = expand_rows(idx, A, ns[off:off + c], ps[off:off + c], uw[off:off + c],
                                   phs[off:off + c], uvs[off:off + c], rs[off:off + c],
                                   codes[off:off + c])
                legal_row = mk
            else:
                c = A
                if nb == 1:
                    rows = ns, ps, uw, phs, uvs, rs, codes
                else:
                    sl = slice(off, off + A)
                    rows = ns[sl], ps[sl], uw[sl], phs[sl], uvs[sl], rs[sl], codes[sl]
                legal_row = None
            off += c
            self.add_edges(t, n, P, upi, *rows, legal_row, c)

    def add_edges(self, t: Tree, n: int, P, upi: float, e_state, e_p, e_uw, e_phi, e_uv, e_rw,
                  e_tc, legal_row, c: int) -> None:
        """Node ``n``'s :class:`Edges` from the imagined rows of its A actions (illegal ones
        inert), ``c`` of them legal: pruning, Eq. 1, Eq. 4, phi and the selection rows. With
        phi "adaptive" (their only reader) the node's mean u (``t.u_node``) and the search's
        running sum of u are kept too."""
        cfg, A = self.cfg, self.A
        prune = cfg.prune_below
        if prune > 0.0:
            base = legal_row if legal_row is not None else [True] * A
            keep = [ok and p >= prune for ok, p in zip(base, e_p)]
            if any(keep) and keep != base:
                P = renormalised(P, keep)
                legal_row = keep
        beta = cfg.beta
        if beta != 0.0 and self.use_scorer:
            sg = self.shaping_gamma
            ph = t.phi[n]
            if cfg.terminal_potential == "zero":
                e_r = [r + beta * (sg * (0.0 if tc else f) - ph)
                       for r, f, tc in zip(e_rw, e_phi, e_tc)]
            else:
                e_r = [r + beta * (sg * f - ph) for r, f in zip(e_rw, e_phi)]
        else:
            e_r = e_rw
        lw, lv = cfg.lambda_wm, cfg.lambda_vlm
        pu = cfg.lambda_pi * upi + self.u_task
        if lv != 0.0 and self.use_scorer:
            e_u = [lw * x + lv * y + pu for x, y in zip(e_uw, e_uv)]
        elif lw != 0.0:
            e_u = [lw * x + pu for x in e_uw] if pu else [lw * x for x in e_uw]
        else:
            e_u = [pu] * A
        if legal_row is not None:
            e_u = [u if ok else 0.0 for u, ok in zip(e_u, legal_row)]
        e_uwm = [lw * x for x in e_uw] if self.split else e_u
        cpp = self.uniform_x if P is self.uniform else [cfg.c_puct * v for v in P]
        e = Edges(e_state, e_p, e_uwm, e_phi, e_uv, e_rw, e_r, e_tc, e_u, legal_row, P, cpp)
        t.edges[n] = e
        t.u_pi[n] = upi
        if self.first_play:
            e.q0 = self.first_play_values(e)
        mode = self.phi_mode
        if mode == "fixed":
            phi = self.phi_fixed
        elif mode == "node":
            phi = t.phi[n]
        else:  # adaptive: the node's mean u and the running mean over the search's edges
            su = sum(e_u)
            t.u_node[n] = su / c
            self.u_sum += su
            self.u_count += c
            phi = self.node_phi(t, n)
        t.phi_used[n] = phi
        if self.split or legal_row is not None or e.q0 is not None:
            self.set_bias(t, n, phi)
        else:  # no visits yet: Q = q_init everywhere
            k = cfg.c_u_max * (1.0 - phi) - cfg.rho_max * phi  # ucb.uncertainty_coefficient
            qi = cfg.q_init
            if k != 0.0:
                e.bias = b = [k * u for u in e_u]
                e.qb = b[:] if qi == 0.0 else [qi + v for v in b]
            else:
                e.bias = self.zeros_float
                e.qb = [qi] * A


def renormalised(P, keep) -> list[float]:
    """The prior over the kept actions, summing to 1 (uniform over them if they had none)."""
    tot = sum(v for v, ok in zip(P, keep) if ok)
    c = sum(keep)
    return [(v / tot if tot > 0 else 1.0 / c) if ok else 0.0 for v, ok in zip(P, keep)]


def expand_rows(idx, A, ns, ps, uw, phs, uvs, rs, codes):
    """Scatter the results of the legal actions ``idx`` into rows of A (illegal: inert)."""
    e_state = [None] * A
    e_p = [0.0] * A
    e_uw = [0.0] * A
    e_phi = [0.0] * A
    e_uv = [0.0] * A
    e_rw = [0.0] * A
    e_tc = [TERM_END] * A
    for j, a in enumerate(idx):
        e_state[a] = ns[j]
        e_p[a] = ps[j]
        e_uw[a] = uw[j]
        e_phi[a] = phs[j]
        e_uv[a] = uvs[j]
        e_rw[a] = rs[j]
        e_tc[a] = codes[j]
    return e_state, e_p, e_uw, e_phi, e_uv, e_rw, e_tc


__all__ = ["Expansion", "renormalised", "expand_rows"]
