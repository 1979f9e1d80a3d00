"""Action priors P(a | s, T): ``make_prior(name, **kw)`` with name in :data:`PRIOR_NAMES`.

``uniform``, ``embedding`` (all-MiniLM-L6-v2), ``openai`` (any OpenAI-compatible endpoint),
``hf`` (SayCan-style scoring with a local causal LM), ``llamacpp`` (a local llama.cpp server),
``learned`` (a small network trained here on the task family: :mod:`.learned`), ``saycan``
(a language model's likelihood times an affordance: :mod:`.saycan`).
Backend modules load lazily: importing this package imports neither torch nor llama.cpp.
"""

from uamcts.models.priors.base import (
    LABELS,
    PRIOR_NAMES,
    CircuitBreaker,
    PriorBackend,
    build_prior_prompt,
    entropy,
    make_prior,
    prior_class,
)
from uamcts.models.priors.uniform import UniformPriorBackend

__all__ = [
    "LABELS",
    "PRIOR_NAMES",
    "CircuitBreaker",
    "PriorBackend",
    "UniformPriorBackend",
    "build_prior_prompt",
    "entropy",
    "make_prior",
    "prior_class",
]
