"""The hybrid UCB of Eq. 5, the phi schedule and the uncertainty of Eq. 4, as plain functions.

:func:`hybrid_ucb`, :func:`rho`, :func:`c_u` and :func:`combined_uncertainty` are the readable
reference over numpy arrays. The search keeps Eq. 5 in two rows per expanded node, on plain
lists: ``qb`` = Q + the uncertainty term (:func:`uncertainty_bias` and :func:`q_plus_bias`, set
at expansion and when phi changes, kept up to date by the backup) and ``x`` = c_puct * P /
(1 + N), so that the score of a row is ``qb + sqrt(N(s)) * x``
(:func:`uamcts.planner.selection.puct_action`). The tests check that both forms agree.

    score(s, a) = Q(s, a) + c_puct * P(a|s) * sqrt(N(s)) / (1 + N(s, a))
                  - rho(phi) * u(s, a) + c_u(phi) * u(s, a)
    rho(phi) = rho_max * phi,    c_u(phi) = c_u_max * (1 - phi)

With one u in both terms they fold into ``(c_u_max * (1 - phi) - rho_max * phi) * u``: early in
the task (phi near 0) uncertainty is a bonus (explore), near the goal (phi near 1) a penalty (be
careful). The split form (``split_uncertainty``) applies the bonus to the epistemic part and the
penalty to the rest.
"""

from __future__ import annotations

import math

import numpy as np

_NEG_INF = float("-inf")


def rho(phi: float, rho_max: float) -> float:
    """Risk penalty weight rho(phi) = rho_max * phi."""
    return rho_max * phi


def c_u(phi: float, c_u_max: float) -> float:
    """Uncertainty bonus weight c_u(phi) = c_u_max * (1 - phi)."""
    return c_u_max * (1.0 - phi)


def uncertainty_coefficient(phi: float, rho_max: float, c_u_max: float) -> float:
    """The folded coefficient of u in Eq. 5: c_u(phi) - rho(phi)."""
    return c_u(phi, c_u_max) - rho(phi, rho_max)


def combined_uncertainty(u_wm, u_vlm, u_pi, lambda_wm: float, lambda_vlm: float,
                         lambda_pi: float):
    """Eq. 4: u(s, a) = lambda_wm * u_wm + lambda_vlm * u_vlm + lambda_pi * u_pi."""
    return lambda_wm * np.asarray(u_wm) + lambda_vlm * np.asarray(u_vlm) + lambda_pi * np.asarray(u_pi)


def hybrid_ucb(q, prior, n_parent: float, n_edge, u, phi: float, c_puct: float, rho_max: float,
               c_u_max: float, u_penalised=None) -> np.ndarray:
    """Eq. 5 for all actions of a node. ``u_penalised`` (split form) defaults to ``u``."""
    q = np.asarray(q, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    up = u if u_penalised is None else np.asarray(u_penalised, dtype=np.float64)
    explore = c_puct * np.asarray(prior, dtype=np.float64) * math.sqrt(n_parent) / (
        1.0 + np.asarray(n_edge, dtype=np.float64))
    return q + explore - rho(phi, rho_max) * up + c_u(phi, c_u_max) * u


def select(scores) -> int:
    """argmax with ties broken towards the lowest action index (deterministic)."""
    return int(np.argmax(np.asarray(scores)))


def adaptive_phi(phi_node: float, u_node: float, u_mean: float, gain: float) -> float:
    """phi = "adaptive": Phi(s) shifted by how uncertain this node is relative to the search.

    ``phi = clip(Phi(s) + gain * (u_node - u_mean) / (u_mean + 1e-8), 0, 1)`` where ``u_node`` is
    the mean u(s, a) over the node's actions and ``u_mean`` the running mean of u over every
    edge the search has created. A node more uncertain than usual is treated as closer to the
    goal-critical phase (more penalty, less bonus): the world model does not learn during a
    search, so exploring its unusual doubts finds model errors more often than plans.
    """
    if u_mean <= 0.0:
        return min(1.0, max(0.0, phi_node))
    return min(1.0, max(0.0, phi_node + gain * (u_node - u_mean) / (u_mean + 1e-8)))


def uncertainty_bias(u, uwm, phi: float, c_u_max: float, rho_max: float,
                     split: bool) -> list[float]:
    """The uncertainty term of Eq. 5 for every edge of a node, as a list.

    One u: ``(c_u_max * (1 - phi) - rho_max * phi) * u`` (:func:`uncertainty_coefficient`);
    split (``split_uncertainty``): ``c_u(phi) * uwm - rho(phi) * (u - uwm)``, the bonus on the
    epistemic part ``uwm`` and the penalty on the rest."""
    cu = c_u_max * (1.0 - phi)
    rh = rho_max * phi
    if split:
        return [cu * x - rh * (v - x) for x, v in zip(uwm, u)]
    k = cu - rh
    return [k * v for v in u] if k != 0.0 else [0.0] * len(u)


def q_plus_bias(w, n, bias, q_init: float, q0=None, legal=None) -> list[float]:
    """The row ``qb`` the selection reads: Q = W / N (unvisited: ``q_init``, or ``q0[a]`` with
    first-play values) plus the uncertainty term ``bias``; -inf on illegal actions."""
    if q0 is not None:
        qb = [(x / c if c else v0) + b for x, c, b, v0 in zip(w, n, bias, q0)]
    else:
        qb = [(x / c if c else q_init) + b for x, c, b in zip(w, n, bias)]
    if legal is not None:
        for a, ok in enumerate(legal):
            if not ok:
                qb[a] = _NEG_INF
    return qb


__all__ = ["rho", "c_u", "uncertainty_coefficient", "combined_uncertainty", "hybrid_ucb",
           "select", "adaptive_phi", "uncertainty_bias", "q_plus_bias"]
