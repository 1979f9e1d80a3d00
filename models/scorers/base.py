"""The progress scorer Phi(s) and its registry.

Contract (DESIGN.md): ``ProgressScorer.score(observations[B], task) -> (phi[B], u_vlm[B])``.

* ``observations``: :class:`~uamcts.models.observation.Observation` objects (or bare States).
* ``task``: any object with ``.instruction: str``; the ``oracle`` also reads
  ``.checklist_progress(state)``.
* ``phi``: float64[B] in [0, 1], the estimated fraction of the task done.
* ``u_vlm``: float64[B], the scorer's uncertainty about phi. ``uncertainty="variance"``
  (default): the variance of the progress estimate, in [0, 0.25]; ``"entropy"``: the entropy in
  nats of the answer distribution over the 11 bins 0, 0.1, ..., 1, in [0, log 11].

Answers are cached by state and task. Any :class:`~uamcts.errors.BackendError` for an
observation ends in the documented fallback for that observation: ``phi = fallback_phi``
(default 0.5) with maximal uncertainty (0.25, or log 11), counted in ``scorer.stats``; fallbacks
are not cached. A circuit breaker skips a failing backend for ``cooldown_s`` seconds after
``max_failures`` consecutive failures.
"""

from __future__ import annotations

import importlib
import logging
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.cache import CallCache, call_key
from uamcts.models.observation import Observation, as_observation, observation_key, task_instruction
from uamcts.models.priors.base import CircuitBreaker

log = logging.getLogger(__name__)

#: The answer bins of the entropy uncertainty: 0, 0.1, ..., 1.
BINS = np.linspace(0.0, 1.0, 11)
UNCERTAINTIES = ("variance", "entropy")
MAX_UNCERTAINTY = {"variance": 0.25, "entropy": float(np.log(len(BINS)))}


def histogram_entropy(values: Sequence[float]) -> float:
    """Entropy (nats) of values rounded to :data:`BINS`."""
    idx = np.clip(np.rint(np.asarray(values, dtype=np.float64) * 10), 0, 10).astype(int)
    p = np.bincount(idx, minlength=len(BINS)) / max(1, len(idx))
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum())


def distribution_stats(p: np.ndarray, values: np.ndarray = BINS) -> tuple[float, float, float]:
    """Mean, variance and entropy of a distribution ``p`` over ``values``."""
    p = np.asarray(p, dtype=np.float64)
    p = p / p.sum()
    mean = float((p * values).sum())
    var = float((p * (values - mean) ** 2).sum())
    nz = p[p > 0]
    return mean, var, float(-(nz * np.log(nz)).sum())


class ProgressScorer(ABC):
    """Base of every progress scorer; subclasses implement :meth:`_score_batch`."""

    name: str = "base"
    #: True where the scorer reads simulator truth a real robot does not have (the oracle)
    privileged: bool = False
    accepts_images: bool = False

    def __init__(
        self,
        *,
        uncertainty: str = "variance",
        fallback_phi: float = 0.5,
        cache_size: int = 4096,
        max_failures: int = 3,
        cooldown_s: float = 30.0,
    ):
        if uncertainty not in UNCERTAINTIES:
            raise UnknownNameError("progress uncertainty", uncertainty, UNCERTAINTIES)
        if not 0.0 <= fallback_phi <= 1.0:
            raise ConfigError("fallback_phi must be in [0, 1]")
        self.uncertainty = uncertainty
        self.fallback_phi = float(fallback_phi)
        self.cache = CallCache(cache_size)
        self.breaker = CircuitBreaker(max_failures, cooldown_s)
        self.stats: dict[str, Any] = {
            "observations": 0,
            "cache_hits": 0,
            "backend_calls": 0,
            "fallbacks": 0,
            "fallback_reasons": {},
        }

    @property
    def label(self) -> str:
        """The name to print in tables and plots; the oracle's says it is privileged."""
        return f"{self.name} (privileged)" if self.privileged else self.name

    @property
    def max_uncertainty(self) -> float:
        return MAX_UNCERTAINTY[self.uncertainty]

    def score(self, observations: Sequence[Observation], task: object) -> tuple[np.ndarray, np.ndarray]:
        obs = [as_observation(o) for o in observations]
        instruction = task_instruction(task)
        n = len(obs)
        phi = np.empty(n)
        u = np.empty(n)
        self.stats["observations"] += n
        extra = self._cache_extra()
        keys = [call_key(observation_key(o), instruction, (), extra) for o in obs]
        todo: list[int] = []
        for i, k in enumerate(keys):
            hit = self.cache.get(k)
            if hit is None:
                todo.append(i)
            else:
                self.stats["cache_hits"] += 1
                phi[i], u[i] = hit
        if todo:
            if self.breaker.is_open:
                results: list[Any] = [BackendError("circuit_open")] * len(todo)
                for r in results:
                    r.kind = "circuit_open"
            else:
                self.stats["backend_calls"] += 1
                try:
                    results = list(self._score_batch([obs[i] for i in todo], task, instruction))
                    if len(results) != len(todo):
                        raise BackendError(f"{self.name} scorer returned {len(results)} results for {len(todo)}")
                except BackendError as e:
                    results = [e] * len(todo)
            for i, r in zip(todo, results):
                if not isinstance(r, Exception):
                    try:
                        p, v = float(r[0]), float(r[1])
                    except (TypeError, ValueError, IndexError):
                        r = BackendError("malformed result")
                    else:
                        if not (np.isfinite(p) and np.isfinite(v)):
                            r = BackendError("non-finite result")
                if isinstance(r, Exception):
                    if not isinstance(r, BackendError):
                        raise r
                    kind = getattr(r, "kind", None) or "malformed"
                    if kind != "circuit_open":
                        self.breaker.failure()
                    phi[i], u[i] = self._fallback(kind, r)
                    continue
                self.breaker.success()
                phi[i] = min(1.0, max(0.0, p))
                u[i] = min(self.max_uncertainty, max(0.0, v))
                self.cache.put(keys[i], (phi[i], u[i]))
        return phi, u

    def info(self) -> dict[str, Any]:
        return {
            "backend": self.name,
            "label": self.label,
            "privileged": self.privileged,
            "uncertainty": self.uncertainty,
            "accepts_images": self.accepts_images,
        }

    def close(self) -> None:
        """Release processes or models; the base has none."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @abstractmethod
    def _score_batch(
        self, observations: list[Observation], task: object, instruction: str
    ) -> list[tuple[float, float] | BackendError]:
        """One ``(phi, u)`` or one BackendError per observation (raise one for all)."""

    def _cache_extra(self) -> str:
        return f"{self.name}|{self.uncertainty}"

    def _fallback(self, reason: str, err: Exception | None = None) -> tuple[float, float]:
        self.stats["fallbacks"] += 1
        reasons = self.stats["fallback_reasons"]
        reasons[reason] = reasons.get(reason, 0) + 1
        if err is not None and reason != "circuit_open":
            log.warning("%s scorer fell back to phi=%.2f (%s): %s", self.name, self.fallback_phi, reason, err)
        return self.fallback_phi, self.max_uncertainty


_REGISTRY: dict[str, str] = {
    "oracle": "uamcts.models.scorers.oracle:OracleScorer",
    "openai": "uamcts.models.scorers.openai_scorer:OpenAIScorer",
    "hf": "uamcts.models.scorers.hf_scorer:HFScorer",
    "learned": "uamcts.models.scorers.learned:LearnedScorer",
}

SCORER_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def register_scorer(name: str, target: str) -> None:
    """Add a scorer ``"module:Class"`` under ``name`` (the ``learned`` scorer registers itself)."""
    _REGISTRY[name] = target
    global SCORER_NAMES
    SCORER_NAMES = tuple(_REGISTRY)


def scorer_class(name: str) -> type[ProgressScorer]:
    if name not in _REGISTRY:
        raise UnknownNameError("progress scorer", name, tuple(_REGISTRY))
    module, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_scorer(name: str, **kwargs: Any) -> ProgressScorer:
    """Build a progress scorer by registry name: ``oracle``, ``openai``, ``hf``."""
    from uamcts.models.options import check_options

    cls = scorer_class(name)
    check_options("scorer", name, cls, kwargs)
    return cls(**kwargs)
