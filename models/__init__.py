"""Models: action priors (LLM), progress scorers (VLM), their adapters, and what they are shown.

Public API::

    from uamcts.models import Observation, describe, make_prior, make_scorer
    prior = make_prior("embedding")                  # uniform, embedding, openai, hf, llamacpp
    probs, u_pi = prior.distribution(Observation(state), task, actions)
    scorer = make_scorer("oracle")                   # oracle (privileged), openai, hf
    phi, u_vlm = scorer.score([Observation(state)], task)

Every backend derives from :class:`~uamcts.models.backend.ModelBackend` (cache, circuit
breaker, counted fallbacks, ``usage()``, ``strict``). Heavy backends (torch, transformers,
llama.cpp) are imported only when built.
"""

from uamcts.models.backend import BackendFallbackError, ModelBackend, usage_delta
from uamcts.models.cache import CallCache, call_key
from uamcts.models.observation import Observation, action_text, as_observation, describe, task_instruction
from uamcts.models.priors import PRIOR_NAMES, PriorBackend, make_prior
from uamcts.models.scorers import (
    SCORER_NAMES,
    ScorerBackend,
    calibrate_trajectory,
    make_scorer,
    voc,
)

__all__ = [
    "BackendFallbackError",
    "CallCache",
    "ModelBackend",
    "Observation",
    "PRIOR_NAMES",
    "PriorBackend",
    "ScorerBackend",
    "SCORER_NAMES",
    "action_text",
    "as_observation",
    "calibrate_trajectory",
    "call_key",
    "describe",
    "make_prior",
    "make_scorer",
    "task_instruction",
    "usage_delta",
    "voc",
]
