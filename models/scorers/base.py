"""The progress scorer Phi(s) and its registry.

Contract (docs/design.md): ``ScorerBackend.score(observations[B], task) -> (phi[B], u_vlm[B])``.

* ``observations``: :class:`~uamcts.models.observation.Observation` objects (or bare States).
* ``task``: any object with ``.instruction: str``; the ``oracle`` also reads
  ``.checklist_progress(state)``.
* ``phi``: float64[B] in [0, 1], the estimated fraction of the task done.
* ``u_vlm``: float64[B], the scorer's uncertainty about phi. ``uncertainty="variance"``
  (default): the variance of the progress estimate, in [0, 0.25]; ``"entropy"``: the entropy in
  nats of the answer distribution over the 11 bins 0, 0.1, ..., 1, in [0, log 11].

Answers are cached by state and task. The questions go through
:class:`~uamcts.models.backend.ModelBackend` (the shared base of the priors, the scorers and the
grounders): any :class:`~uamcts.errors.BackendError` for an observation ends in the documented
fallback for that observation, ``phi = fallback_phi`` (default 0.5) with maximal uncertainty
(0.25, or log 11), counted in ``scorer.usage()`` (and ``scorer.stats``), never cached;
``strict=True`` raises :class:`~uamcts.models.backend.BackendFallbackError` instead. The circuit
breaker skips a failing backend for ``cooldown_s`` seconds (after one transport failure, or
``max_failures`` other ones in a row).
"""

from __future__ import annotations

import importlib
from abc import abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, UnknownNameError
from uamcts.models.backend import ModelBackend
from uamcts.models.cache import call_key
from uamcts.models.observation import Observation, as_observation, observation_key, task_instruction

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


def members_phi_u(members: np.ndarray, uncertainty: str) -> list[tuple[float, float]]:
    """An ensemble's answers [K, B] -> per observation (Phi: the members' mean, u: their
    variance or the entropy of their histogram)."""
    phi = members.mean(0)
    if uncertainty == "variance":
        u = members.var(0)
    else:
        u = np.array([histogram_entropy(members[:, i]) for i in range(members.shape[1])])
    return [(float(p), float(v)) for p, v in zip(phi, u)]


class ScorerBackend(ModelBackend):
    """Base of every progress scorer; subclasses implement :meth:`_score_batch`.

    Options: ``uncertainty``, ``fallback_phi``, and those of
    :class:`~uamcts.models.backend.ModelBackend` (``cache_size``, the breaker's, ``strict``).
    """

    kind = "scorer"
    name: str = "base"
    #: True where the scorer reads simulator truth a real robot does not have (the oracle)
    privileged: bool = False
    accepts_images: bool = False

    NUMBER_OPTIONS = {"fallback_phi": (False, 0.0, 1.0)}

    def __init__(self, *, uncertainty: str = "variance", fallback_phi: float = 0.5, **kw: Any):
        if uncertainty not in UNCERTAINTIES:
            raise UnknownNameError("progress uncertainty", uncertainty, UNCERTAINTIES)
        self.check_option_values({"fallback_phi": fallback_phi})
        super().__init__(**kw)
        self.uncertainty = uncertainty
        self.fallback_phi = float(fallback_phi)
        self.stats["observations"] = 0  # = calls: the name scorers always had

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
        self.stats["observations"] += n
        extra = self._cache_extra()
        keys = [call_key(observation_key(o), instruction, (), extra) for o in obs]
        answers = self._guarded_batch(
            keys,
            compute=lambda todo: self._score_batch([obs[i] for i in todo], task, instruction),
            fallback=lambda reason, err: (self.fallback_phi, self.max_uncertainty),
            validate=self._checked,
        )
        phi = np.empty(n)
        u = np.empty(n)
        for i, (p, v) in enumerate(answers):
            phi[i], u[i] = p, v
        return phi, u

    def info(self) -> dict[str, Any]:
        return {
            "backend": self.name,
            "label": self.label,
            "privileged": self.privileged,
            "uncertainty": self.uncertainty,
            "accepts_images": self.accepts_images,
        }

    @abstractmethod
    def _score_batch(
        self, observations: list[Observation], task: object, instruction: str
    ) -> list[tuple[float, float] | BackendError]:
        """One ``(phi, u)`` or one BackendError per observation (raise one for all)."""

    def _cache_extra(self) -> str:
        return f"{self.name}|{self.uncertainty}"

    def _checked(self, r: Any) -> tuple[float, float]:
        """One raw ``(phi, u)`` -> clipped to [0, 1] and [0, max_uncertainty]; BackendError if it
        is no pair of finite numbers."""
        try:
            p, v = float(r[0]), float(r[1])
        except (TypeError, ValueError, IndexError):
            raise BackendError("malformed result") from None
        if not (np.isfinite(p) and np.isfinite(v)):
            raise BackendError("non-finite result")
        return min(1.0, max(0.0, p)), min(self.max_uncertainty, max(0.0, v))


_REGISTRY: dict[str, str] = {
    "oracle": "uamcts.models.scorers.oracle:OracleScorer",
    "openai": "uamcts.models.scorers.openai_scorer:OpenAIScorer",
    "hf": "uamcts.models.scorers.hf_scorer:HFScorer",
    "learned": "uamcts.models.scorers.learned:LearnedScorer",
    "frames": "uamcts.models.scorers.frames:FramesScorer",
}

SCORER_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def register_scorer(name: str, target: str) -> None:
    """Add a scorer ``"module:Class"`` under ``name`` (the ``learned`` scorer registers itself)."""
    _REGISTRY[name] = target
    global SCORER_NAMES
    SCORER_NAMES = tuple(_REGISTRY)


def scorer_class(name: str) -> type[ScorerBackend]:
    if name not in _REGISTRY:
        raise UnknownNameError("progress scorer", name, tuple(_REGISTRY))
    module, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_scorer(name: str, **kwargs: Any) -> ScorerBackend:
    """Build a progress scorer by registry name: ``oracle``, ``openai``, ``hf``."""
    from uamcts.models.options import check_options

    cls = scorer_class(name)
    check_options("scorer", name, cls, kwargs)
    return cls(**kwargs)
