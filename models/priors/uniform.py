"""The uniform prior: every candidate action equally likely, u_pi = log A (maximal)."""

from __future__ import annotations

import numpy as np

from uamcts.models.observation import Observation
from uamcts.models.priors.base import PriorBackend


class UniformPriorBackend(PriorBackend):
    name = "uniform"

    def __init__(self, *, entropy_unit: str = "nats", cache_size: int = 0, **kw):
        super().__init__(mix=kw.pop("mix", 0.0), entropy_unit=entropy_unit, cache_size=cache_size, **kw)

    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        return np.ones(len(texts))
