"""The action prior P(a | s, T) and its registry.

Contract (docs/design.md):
``PriorBackend.distribution(observation, task, actions) -> (probs[A], u_pi)``.

* ``observation``: an :class:`~uamcts.models.observation.Observation` (or a bare State).
* ``task``: any object with ``.instruction: str`` (or the instruction itself).
* ``actions``: vocabulary Actions (their ``.text`` is what a language model reads) or strings.
* ``probs``: float64[A], every entry > 0 (a mix with uniform of weight ``mix`` keeps every
  legal action possible), summing to 1.
* ``u_pi``: the entropy of ``probs`` in nats (``entropy="normalized"``: divided by log A).

Every backend goes through :meth:`PriorBackend.distribution`, which asks its question through
:class:`~uamcts.models.backend.ModelBackend` (the shared base of the priors, the scorers and the
grounders): answers are cached by state, task and action set, and any
:class:`~uamcts.errors.BackendError` (timeouts, HTTP errors, refusals, malformed answers) ends in
the documented fallback: the uniform distribution with maximal u_pi, counted in
``prior.usage()`` (and ``prior.stats["fallbacks"]`` / ``["fallback_reasons"]``), never cached;
``strict=True`` raises :class:`~uamcts.models.backend.BackendFallbackError` instead. The circuit
breaker skips a failing backend for ``cooldown_s`` seconds (after one transport failure, or
``max_failures`` other ones in a row), so a dead server costs one timeout, not one a node.
"""

from __future__ import annotations

import importlib
import logging
import string
from abc import abstractmethod
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.backend import CircuitBreaker, ModelBackend
from uamcts.models.cache import call_key
from uamcts.models.observation import (
    Observation,
    action_text,
    as_observation,
    observation_key,
    task_instruction,
)

log = logging.getLogger(__name__)

#: Single-character answer labels, in order; 62 of them (the action list has 51 entries).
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


class PriorBackend(ModelBackend):
    """Base of every action prior; subclasses implement :meth:`_probabilities`.

    Options: ``mix`` (the weight of uniform mixed in), ``entropy_unit``, and those of
    :class:`~uamcts.models.backend.ModelBackend` (``cache_size``, the breaker's, ``strict``).
    """

    kind = "prior"
    #: registry name
    name: str = "base"
    #: whether the backend reads the observation's RGB frame
    accepts_images: bool = False
    #: whether the backend reads privileged simulator state beyond the description
    privileged: bool = False

    NUMBER_OPTIONS = {"mix": (False, 0.0, 1.0)}

    def __init__(self, *, mix: float = 0.05, entropy_unit: str = "nats", **kw: Any):
        self.check_option_values({"mix": mix})
        if entropy_unit not in ("nats", "normalized"):
            raise UnknownNameError("entropy unit", entropy_unit, ("nats", "normalized"))
        super().__init__(**kw)
        self.mix = float(mix)
        self.entropy_unit = entropy_unit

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
        key = call_key(observation_key(obs), instruction, texts, self._cache_extra())
        p, u = self._guarded(
            key,
            compute=lambda: self._probabilities(obs, instruction, texts),
            fallback=lambda reason, err: self._fallback_distribution(obs, texts),
            validate=lambda raw: self._finish(raw, n),
        )
        return p.copy(), u  # the cached array stays the cache's

    def _fallback_distribution(self, obs: Observation, texts: list[str]):
        """What a failed call answers with: the uniform distribution (u_pi maximal)."""
        return self._uniform(len(texts))

    def info(self) -> dict[str, Any]:
        """What results record about this prior (never a key or a secret)."""
        return {
            "backend": self.name,
            "privileged": self.privileged,
            "mix": self.mix,
            "entropy_unit": self.entropy_unit,
            "accepts_images": self.accepts_images,
        }

    # -- for subclasses ------------------------------------------------------------------------
    @abstractmethod
    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        """Unnormalised non-negative weights over ``texts``; raise BackendError on failure."""

    # -- internals -----------------------------------------------------------------------------
    def _finish(self, raw: Any, n: int) -> tuple[np.ndarray, float]:
        """Checked weights -> (probabilities mixed with uniform, u_pi); BackendError if invalid."""
        try:
            p = np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError):
            raise BackendError(f"{self.name} prior returned no array of weights") from None
        if p.shape != (n,) or not np.all(np.isfinite(p)) or np.any(p < 0) or p.sum() <= 0:
            raise BackendError(f"{self.name} prior returned an invalid distribution")
        p = p / p.sum()
        p = (1.0 - self.mix) * p + self.mix / n
        p = p / p.sum()
        return p, self._uncertainty(p)

    def _uncertainty(self, p: np.ndarray) -> float:
        h = entropy(p)
        if self.entropy_unit == "normalized":
            return h / np.log(len(p)) if len(p) > 1 else 0.0
        return h

    def _uniform(self, n: int) -> tuple[np.ndarray, float]:
        """The fallback: every action equally likely, maximal u_pi."""
        p = np.full(n, 1.0 / n)
        return p, self._uncertainty(p)


# -- registry ----------------------------------------------------------------------------------
_REGISTRY: dict[str, str] = {
    "uniform": "uamcts.models.priors.uniform:UniformPriorBackend",
    "embedding": "uamcts.models.priors.embedding:EmbeddingPrior",
    "openai": "uamcts.models.priors.openai_prior:OpenAIPrior",
    "hf": "uamcts.models.priors.hf_prior:HFPrior",
    "llamacpp": "uamcts.models.priors.llamacpp:LlamaCppPrior",
    "learned": "uamcts.models.priors.learned:LearnedPrior",
    "saycan": "uamcts.models.priors.saycan:SayCanPrior",
}

PRIOR_NAMES: tuple[str, ...] = tuple(_REGISTRY)

__all__ = ["CircuitBreaker", "LABELS", "PRIOR_NAMES", "PriorBackend", "SYSTEM_PROMPT",
           "build_prior_prompt", "entropy", "labels_for", "make_prior", "prior_class"]


def prior_class(name: str) -> type[PriorBackend]:
    if name not in _REGISTRY:
        raise UnknownNameError("prior", name, PRIOR_NAMES)
    module, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_prior(name: str, **kwargs: Any) -> PriorBackend:
    """Build a prior by registry name: ``uniform``, ``embedding``, ``openai``, ``hf``, ``llamacpp``,
    ``learned``, ``saycan``."""
    from uamcts.models.options import check_options

    cls = prior_class(name)
    check_options("prior", name, cls, kwargs)
    return cls(**kwargs)
