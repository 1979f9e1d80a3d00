"""The action prior P(a | s, T) and its registry.

Contract (DESIGN.md): ``Prior.distribution(observation, task, actions) -> (probs[A], u_pi)``.

* ``observation``: an :class:`~uamcts.models.observation.Observation` (or a bare State).
* ``task``: any object with ``.instruction: str`` (or the instruction itself).
* ``actions``: vocabulary Actions (their ``.text`` is what a language model reads) or strings.
* ``probs``: float64[A], every entry > 0 (a mix with uniform of weight ``mix`` keeps every
  legal action possible), summing to 1.
* ``u_pi``: the entropy of ``probs`` in nats (``entropy="normalized"``: divided by log A).

Every backend goes through :meth:`Prior.distribution`, which caches answers by state, task and
action set, and turns any :class:`~uamcts.errors.BackendError` (timeouts, HTTP errors, refusals,
malformed answers) into the documented fallback: the uniform distribution with maximal u_pi,
counted in ``prior.stats["fallbacks"]`` and ``prior.stats["fallback_reasons"]``. Fallbacks are
not cached. After ``max_failures`` consecutive failures the backend is skipped for
``cooldown_s`` seconds (a circuit breaker), so a dead server costs one timeout, not one a node.
"""

from __future__ import annotations

import importlib
import logging
import string
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.cache import CallCache, call_key
from uamcts.models.observation import (
    Observation,
    action_text,
    as_observation,
    observation_key,
    task_instruction,
)

log = logging.getLogger(__name__)

#: Single-character answer labels, in order; 62 of them (the action list has 54 entries).
LABELS = string.ascii_uppercase + string.ascii_lowercase + string.digits

SYSTEM_PROMPT = (
    "You are the task planner of a household robot in a kitchen. Given the task, the current "
    "scene and the list of possible next actions, you choose the single best next action."
)


def labels_for(n: int) -> list[str]:
    if n > len(LABELS):
        raise ConfigError(f"at most {len(LABELS)} candidate actions can be labelled, got {n}")
    return list(LABELS[:n])


def build_prior_prompt(
    instruction: str, description: str, texts: Sequence[str], *, labelled: bool = True
) -> str:
    """The user prompt of the priors: instruction, scene description, the lettered actions."""
    lines = [f"Task: {instruction}", f"Scene: {description}", "Possible next actions:"]
    if labelled:
        for lab, t in zip(labels_for(len(texts)), texts):
            lines.append(f"{lab}. {t}")
        lines.append("Answer with the letter of the best next action only.")
    else:
        lines += [f"- {t}" for t in texts]
        lines.append("Answer with the best next action only, exactly as written above.")
    return "\n".join(lines)


def entropy(p: np.ndarray) -> float:
    p = np.asarray(p, dtype=np.float64)
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum())


class CircuitBreaker:
    """Skip a backend for ``cooldown_s`` after ``max_failures`` consecutive failures."""

    def __init__(self, max_failures: int = 3, cooldown_s: float = 30.0, clock=time.monotonic):
        self.max_failures = int(max_failures)
        self.cooldown_s = float(cooldown_s)
        self._clock = clock
        self.consecutive = 0
        self.open_until = 0.0

    @property
    def is_open(self) -> bool:
        return self.max_failures > 0 and self._clock() < self.open_until

    def success(self) -> None:
        self.consecutive = 0

    def failure(self) -> None:
        self.consecutive += 1
        if self.max_failures > 0 and self.consecutive >= self.max_failures:
            self.open_until = self._clock() + self.cooldown_s
            self.consecutive = 0


class Prior(ABC):
    """Base of every action prior; subclasses implement :meth:`_probabilities`."""

    #: registry name
    name: str = "base"
    #: whether the backend reads the observation's RGB frame
    accepts_images: bool = False
    #: whether the backend reads privileged simulator state beyond the description
    privileged: bool = False

    def __init__(
        self,
        *,
        mix: float = 0.05,
        entropy_unit: str = "nats",
        cache_size: int = 4096,
        max_failures: int = 3,
        cooldown_s: float = 30.0,
    ):
        if not 0.0 <= mix <= 1.0:
            raise ConfigError(f"mix must be in [0, 1], got {mix}")
        if entropy_unit not in ("nats", "normalized"):
            raise UnknownNameError("entropy unit", entropy_unit, ("nats", "normalized"))
        self.mix = float(mix)
        self.entropy_unit = entropy_unit
        self.cache = CallCache(cache_size)
        self.breaker = CircuitBreaker(max_failures, cooldown_s)
        self.stats: dict[str, Any] = {
            "calls": 0,
            "cache_hits": 0,
            "backend_calls": 0,
            "fallbacks": 0,
            "fallback_reasons": {},
        }

    # -- public --------------------------------------------------------------------------------
    def distribution(
        self, observation: Observation, task: object, actions: Sequence[object]
    ) -> tuple[np.ndarray, float]:
        obs = as_observation(observation)
        instruction = task_instruction(task)
        texts = [action_text(a) for a in actions]
        n = len(texts)
        if n == 0:
            raise ConfigError("a prior needs at least one candidate action")
        self.stats["calls"] += 1
        key = call_key(observation_key(obs), instruction, texts, self._cache_extra())
        hit = self.cache.get(key)
        if hit is not None:
            self.stats["cache_hits"] += 1
            return hit[0].copy(), hit[1]

        if self.breaker.is_open:
            return self._fallback(n, "circuit_open")
        try:
            self.stats["backend_calls"] += 1
            p = np.asarray(self._probabilities(obs, instruction, texts), dtype=np.float64)
            if p.shape != (n,) or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
                raise BackendError(f"{self.name} prior returned an invalid distribution")
        except BackendError as e:
            self.breaker.failure()
            return self._fallback(n, getattr(e, "kind", None) or "malformed", e)
        self.breaker.success()
        p = p / p.sum()
        p = (1.0 - self.mix) * p + self.mix / n
        p = p / p.sum()
        out = (p, self._uncertainty(p))
        self.cache.put(key, out)
        return p.copy(), out[1]

    def info(self) -> dict[str, Any]:
        """What results record about this prior (never a key or a secret)."""
        return {
            "backend": self.name,
            "privileged": self.privileged,
            "mix": self.mix,
            "entropy_unit": self.entropy_unit,
            "accepts_images": self.accepts_images,
        }

    def close(self) -> None:
        """Release processes or models; the base has none."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- for subclasses ------------------------------------------------------------------------
    @abstractmethod
    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        """Unnormalised non-negative weights over ``texts``; raise BackendError on failure."""

    def _cache_extra(self) -> str:
        return self.name

    # -- internals -----------------------------------------------------------------------------
    def _uncertainty(self, p: np.ndarray) -> float:
        h = entropy(p)
        if self.entropy_unit == "normalized":
            return h / np.log(len(p)) if len(p) > 1 else 0.0
        return h

    def _fallback(self, n: int, reason: str, err: Exception | None = None) -> tuple[np.ndarray, float]:
        self.stats["fallbacks"] += 1
        reasons = self.stats["fallback_reasons"]
        reasons[reason] = reasons.get(reason, 0) + 1
        if err is not None:
            log.warning("%s prior fell back to uniform (%s): %s", self.name, reason, err)
        p = np.full(n, 1.0 / n)
        return p, self._uncertainty(p)


# -- registry ----------------------------------------------------------------------------------
_REGISTRY: dict[str, str] = {
    "uniform": "uamcts.models.priors.uniform:UniformPrior",
    "embedding": "uamcts.models.priors.embedding:EmbeddingPrior",
    "openai": "uamcts.models.priors.openai_prior:OpenAIPrior",
    "hf": "uamcts.models.priors.hf_prior:HFPrior",
    "llamacpp": "uamcts.models.priors.llamacpp:LlamaCppPrior",
    "learned": "uamcts.models.priors.learned:LearnedPrior",
}

PRIOR_NAMES: tuple[str, ...] = tuple(_REGISTRY)


def prior_class(name: str) -> type[Prior]:
    if name not in _REGISTRY:
        raise UnknownNameError("prior", name, PRIOR_NAMES)
    module, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_prior(name: str, **kwargs: Any) -> Prior:
    """Build a prior by registry name: ``uniform``, ``embedding``, ``openai``, ``hf``, ``llamacpp``."""
    from uamcts.models.options import check_options

    cls = prior_class(name)
    check_options("prior", name, cls, kwargs)
    return cls(**kwargs)
