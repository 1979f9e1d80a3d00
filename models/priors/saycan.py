"""The SayCan product prior: what a language model would say, times what can be done.

    P(a) ∝ P_LM(a | instruction, scene) ** lm_weight  ×  affordance(a | state) ** affordance_weight

(Ahn et al. 2022, "Do As I Can, Not As I Say"). The two parts:

* **LM**: any other prior built from options, ``lm`` in :data:`LM_NAMES` (``hf``, ``llamacpp``,
  ``openai``, ``embedding``) with ``lm_options`` (their own options; ``mix`` defaults to 0 here,
  the product's own ``mix`` keeps every action possible);
* **affordance**: ``world_model`` (default): the shipped world model's ``p_success`` of the
  action from the state (:func:`uamcts.models.world_model.load_world_model`, ``affordance_options``
  ``{"path": ..., "backend": "numpy"}``), or ``learned``: the learned prior's probability of the
  action (``affordance_options`` are its options). A candidate text that is no vocabulary action
  gets the least affordance of the known ones.

The product goes through the shared :class:`~uamcts.models.priors.base.PriorBackend` machinery (cache by
state, task and action set, circuit breaker, the uniform ``mix``, u_pi = entropy). Fallbacks:

* the LM part fell back (its own counted fallback: a timeout, a dead server, a model error, ...)
  -> the **affordance alone** (``affordance ** affordance_weight``), counted as this prior's
  fallback with reason ``lm_<the LM's reason>`` (so ``usage()`` says so, ``strict=True`` raises,
  the answer is not cached, and after ``max_failures`` in a row the breaker skips the LM for
  ``cooldown_s`` and serves the affordance alone meanwhile, reason ``circuit_open``);
* the affordance failed too (or gives every action 0) -> uniform, as every prior.

``usage()`` adds ``lm_fallbacks`` (calls where the LM part fell back) to the base's counts;
``info()`` names both parts (``lm``: the LM prior's own ``info()``; ``affordance``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.observation import Observation
from uamcts.models.priors.base import PriorBackend, make_prior
from uamcts.domain.vocabulary import ACTIONS

#: the priors the LM part may be
LM_NAMES = ("hf", "llamacpp", "openai", "embedding")
#: the affordances
AFFORDANCES = ("world_model", "learned")

_TEXT_INDEX = {a.text: a.index for a in ACTIONS}
_TEXT_INDEX.update({a.name: a.index for a in ACTIONS})


class SayCanPrior(PriorBackend):
    """See the module docstring."""

    name = "saycan"
    NUMBER_OPTIONS = {"lm_weight": (False, 0.0, math.inf), "affordance_weight": (False, 0.0, math.inf)}

    def __init__(
        self,
        *,
        lm: str = "hf",
        lm_options: dict[str, Any] | None = None,
        affordance: str = "world_model",
        affordance_options: dict[str, Any] | None = None,
        lm_weight: float = 1.0,
        affordance_weight: float = 1.0,
        **kw: Any,
    ):
        self.check_option_values({"lm_weight": lm_weight, "affordance_weight": affordance_weight})
        if lm not in LM_NAMES:
            raise UnknownNameError("saycan lm prior", lm, LM_NAMES)
        if affordance not in AFFORDANCES:
            raise UnknownNameError("saycan affordance", affordance, AFFORDANCES)
        if lm_options is not None and not isinstance(lm_options, dict):
            raise ConfigError("lm_options must be a JSON object")
        if affordance_options is not None and not isinstance(affordance_options, dict):
            raise ConfigError("affordance_options must be a JSON object")
        super().__init__(**kw)
        self.lm_weight = float(lm_weight)
        self.affordance_weight = float(affordance_weight)
        self.affordance = affordance
        self.affordance_options = dict(affordance_options or {})
        self._world_model = None
        self._learned = None
        if affordance == "world_model":
            from uamcts.models.world_model.inference import load_world_model

            unknown = set(self.affordance_options) - {"path", "backend"}
            if unknown:
                raise ConfigError(f"unknown affordance_options {sorted(unknown)} for the world model; "
                                  "valid: path, backend")
            self._world_model = load_world_model(self.affordance_options.get("path"),
                                                 self.affordance_options.get("backend", "numpy"))
        else:
            self._learned = make_prior("learned", **{"mix": 0.0, **self.affordance_options})
        self.lm_name = lm
        self.lm = make_prior(lm, **{"mix": 0.0, **(lm_options or {})})
        self.accepts_images = self.lm.accepts_images
        self.privileged = bool(self.lm.privileged)
        self.stats.update({"lm_fallbacks": 0})
        self._task: object = None

    # -- public --------------------------------------------------------------------------------
    def distribution(self, observation: Observation, task: object, actions: Sequence[object]):
        """As :meth:`PriorBackend.distribution`, with the affordance alone as the fallback
        (module doc)."""
        self._task = task  # the parts read the task itself (the learned one: its understood goal)
        return super().distribution(observation, task, actions)

    def _fallback_distribution(self, obs: Observation, texts: list[str]):
        return self._affordance_only(obs, texts)

    def affordances(self, obs: Observation, texts: list[str]) -> np.ndarray:
        """affordance(a | state) in [0, 1] for each candidate text (before the exponent)."""
        idx = [_TEXT_INDEX.get(t, -1) for t in texts]
        known = sorted({i for i in idx if i >= 0})
        if not known:
            raise BackendError("no candidate is a vocabulary action: no affordance to read")
        if self._world_model is not None:
            _, p_success, _ = self._world_model.step([obs.state] * len(known), known)
            by_index = dict(zip(known, np.clip(np.asarray(p_success, dtype=np.float64), 0.0, 1.0)))
        else:
            assert self._learned is not None
            fallbacks = self._learned.stats["fallbacks"]
            p, _ = self._learned.distribution(obs, self._task if self._task is not None else "",
                                              [ACTIONS[i] for i in known])
            if self._learned.stats["fallbacks"] > fallbacks:
                raise BackendError("the learned affordance fell back (no goal understood?)")
            by_index = dict(zip(known, p))
        floor = min(by_index.values())
        return np.array([by_index[i] if i >= 0 else floor for i in idx], dtype=np.float64)

    def usage(self) -> dict[str, Any]:
        return {**super().usage(), "lm_fallbacks": int(self.stats["lm_fallbacks"])}

    def info(self) -> dict[str, Any]:
        aff: dict[str, Any] = {"name": self.affordance}
        if self._world_model is not None:
            aff.update({"quantity": "p_success", "source": str(self._world_model.source)})
        else:
            assert self._learned is not None
            aff.update({"quantity": "P_learned(a)", **self._learned.info()})
        return {**super().info(), "lm": self.lm.info(), "affordance": aff, "lm_weight": self.lm_weight,
                "affordance_weight": self.affordance_weight,
                "fallback": "the affordance alone when the LM part falls back; uniform when both fail"}

    def close(self) -> None:
        self.lm.close()
        if self._learned is not None:
            self._learned.close()

    # -- internals -----------------------------------------------------------------------------
    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        before = dict(self.lm.stats["fallback_reasons"])
        fallbacks = self.lm.stats["fallbacks"]
        p_lm, _ = self.lm.distribution(obs, self._task if self._task is not None else instruction, texts)
        if self.lm.stats["fallbacks"] > fallbacks:
            self.stats["lm_fallbacks"] += 1
            after = self.lm.stats["fallback_reasons"]
            reason = next((r for r, k in after.items() if k > before.get(r, 0)), "fallback")
            err = BackendError(f"the {self.lm_name} LM part fell back ({reason}): the affordance alone")
            err.kind = f"lm_{reason}"
            raise err
        aff = self.affordances(obs, texts)
        return np.power(p_lm, self.lm_weight) * np.power(aff, self.affordance_weight)

    def _affordance_only(self, obs: Observation, texts: list[str]) -> tuple[np.ndarray, float]:
        try:
            return self._finish(np.power(self.affordances(obs, texts), self.affordance_weight), len(texts))
        except BackendError:
            return self._uniform(len(texts))

    def _cache_extra(self) -> str:
        goal = ""
        if self._learned is not None:
            from uamcts.models.scorers.task_text import goal_label, understood_goal

            goal = goal_label(understood_goal(self._task if self._task is not None else ""))
        return (f"saycan|{self.lm._cache_extra()}|{self.lm_weight}|{self.affordance}|"
                f"{sorted(self.affordance_options.items())}|{self.affordance_weight}|{goal}")
