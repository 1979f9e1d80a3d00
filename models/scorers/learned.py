"""The ``learned`` progress scorer: a small ensemble trained here on the task family (never T1-T5).

It sees what a robot that hears the instruction sees: the State's facts and the goal the agent
understood from the words (the task view's ``understood_goal``; given only a text, the ``rules``
grounder's reading of it; never the task's goal literals or checklist). It is NOT privileged.
A goal of n object goals is read one at a time, as the single-object family it was trained on
(:func:`~uamcts.models.scorers.task_text.active_spec`): with k of them done before the active
one, each member's phi is ``(k + phi_active) / n``, so progress runs from 0 to 1 across the whole
goal (a goal of one object, T1-T5, is read exactly as before).

* phi = the mean of the ensemble members' sigmoid outputs (trained by cross-entropy on the
  checklist progress of symbolic expert and perturbed states of the training tasks);
* u_VLM (``uncertainty="variance"``): the variance of the members' phi (their disagreement),
  in [0, 0.25]; ``"entropy"``: the entropy of the members' answers rounded to the 11 bins.

``make_scorer("learned")`` loads the shipped checkpoint ``models/checkpoints/scorer_learned/``;
``make_scorer("learned", checkpoint=PATH)`` another one (``uamcts train-scorer --out PATH``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uamcts.models.observation import Observation
from uamcts.models.scorers.base import ScorerBackend, members_phi_u
from uamcts.models.learned.features import state_inputs
from uamcts.models.learned.network import load_checkpoint, scorer_forward
from uamcts.models.scorers.task_text import (active_spec, goal_label, parse_instruction,
                                             understood_goal)


class LearnedScorer(ScorerBackend):
    """See the module docstring."""

    name = "learned"
    privileged = False

    def __init__(self, *, checkpoint=None, **kw: Any):
        super().__init__(**kw)
        self.checkpoint = load_checkpoint(checkpoint, kind="scorer")
        self.config = self.checkpoint.config
        self._tensors = self.checkpoint.tensors
        self._digest = str(self.checkpoint.meta.get("tensors_sha256", ""))[:16]

    def predict_members(self, facts: np.ndarray, instruction: str, goal=None) -> np.ndarray:
        """float64[K, B]: every member's phi for fact vectors ``facts`` [B, F]; ``goal`` the
        understood goal (None: the rules grounder's reading of ``instruction``)."""
        facts = np.asarray(facts, dtype=bool)
        if goal is None:
            goal = understood_goal(instruction)
        if goal is None:
            X = state_inputs(facts, parse_instruction(instruction), raw_facts=self.config.raw_facts)
            return scorer_forward(self._tensors, X)
        groups: dict = {}
        for i, f in enumerate(facts):
            spec, k, n = active_spec(goal, f)
            groups.setdefault((spec, k, n), []).append(i)
        out = None
        for (spec, k, n), idx in groups.items():
            X = state_inputs(facts[idx], spec, raw_facts=self.config.raw_facts)
            m = scorer_forward(self._tensors, X)
            if n > 1:
                m = (k + m) / n
            if out is None:
                out = np.empty((m.shape[0], len(facts)))
            out[:, idx] = m
        return out

    def score(self, observations, task):
        # the goal of this call: read by _score_batch and part of the cache key
        self._goal = understood_goal(task)
        return super().score(observations, task)

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        facts = np.stack([o.state.facts for o in observations])
        members = self.predict_members(facts, instruction, getattr(self, "_goal", None))
        return members_phi_u(members, self.uncertainty)

    def _cache_extra(self) -> str:
        return (f"{self.name}|{self.uncertainty}|{self._digest}|"
                f"{goal_label(getattr(self, '_goal', None))}")

    def info(self) -> dict[str, Any]:
        return {**super().info(), "checkpoint": str(self.checkpoint.path), "members": self.config.members,
                "inputs": "state facts + the understood goal (one object goal at a time); "
                          "never the task's goal facts"}
