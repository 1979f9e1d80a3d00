"""Potential-based shaping (Eq. 1) and the shaped discounted return of a rollout (Eq. 2).

    Eq. 1   r'(s, a, s') = r(s, a, s') + beta * (gamma * Phi(s') - Phi(s))
    Eq. 2   G = sum_{t < H} gamma^t r'_t + alpha * gamma^H * Phi(s_H)

Phi is the progress of the scorer. With p_success (``feasibility="expected"``) each step is
weighted by the probability that the imagined trajectory is still alive:

    G_t = p_t * (r'_t + gamma * G_{t+1}) - (1 - p_t) * violation_penalty,   G_H = alpha * Phi(s_H)

which is Eq. 2 when every p_t = 1. A terminal s_{t+1} ends the sum (no bootstrap after it).

``shaping_gamma`` (None: gamma) is the discount inside the shaping term of Eq. 1 only; the
return's own discount stays gamma (PlannerConfig.shaping_gamma says why 1.0 is an option).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def shaped_reward(r, phi_s, phi_next, beta: float, gamma: float, shaping_gamma: float | None = None):
    """Eq. 1 (works on scalars and arrays)."""
    sg = gamma if shaping_gamma is None else shaping_gamma
    return np.asarray(r) + beta * (sg * np.asarray(phi_next) - np.asarray(phi_s))


def shaped_return(rewards: Sequence[float], phis: Sequence[float], beta: float, gamma: float,
                  alpha: float, p_success: Sequence[float] | None = None,
                  violation_penalty: float = 0.0, terminal_at: int | None = None,
                  shaping_gamma: float | None = None) -> float:
    """Eq. 2 for one trajectory: ``rewards[t]`` = r(s_t, a_t, s_{t+1}), ``phis[t]`` = Phi(s_t).

    ``len(phis) == len(rewards) + 1``. ``terminal_at=t`` means s_{t+1} is terminal: the sum stops
    after step t and there is no bootstrap. ``p_success`` weights the steps as in the module doc.
    """
    h = len(rewards)
    if len(phis) != h + 1:
        raise ValueError(f"need {h + 1} potentials for {h} rewards, got {len(phis)}")
    p = [1.0] * h if p_success is None else list(p_success)
    sg = gamma if shaping_gamma is None else shaping_gamma
    last = h if terminal_at is None else terminal_at + 1
    g = 0.0 if terminal_at is not None else alpha * phis[h]
    for t in reversed(range(last)):
        rs = rewards[t] + beta * (sg * phis[t + 1] - phis[t])
        g = p[t] * (rs + gamma * g) - (1.0 - p[t]) * violation_penalty
    return float(g)


__all__ = ["shaped_reward", "shaped_return"]
