"""The ``learned`` progress scorer: a small ensemble trained here on the task family (never T1-T5).

It sees what a robot that hears the instruction sees: the State's facts and the instruction
text, read through :func:`~uamcts.models.scorers.task_text.parse_instruction` (template, object,
target from the words; never the task's goal literals or checklist). It is NOT privileged.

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
from uamcts.models.scorers.base import ProgressScorer, histogram_entropy
from uamcts.models.scorers.learned_features import state_inputs
from uamcts.models.scorers.learned_net import load_checkpoint, scorer_forward
from uamcts.models.scorers.task_text import parse_instruction


class LearnedScorer(ProgressScorer):
    """See the module docstring."""

    name = "learned"
    privileged = False

    def __init__(self, *, checkpoint=None, **kw: Any):
        super().__init__(**kw)
        self.checkpoint = load_checkpoint(checkpoint, kind="scorer")
        self.config = self.checkpoint.config
        self._tensors = self.checkpoint.tensors
        self._digest = str(self.checkpoint.meta.get("tensors_sha256", ""))[:16]

    def predict_members(self, facts: np.ndarray, instruction: str) -> np.ndarray:
        """float64[K, B]: every member's phi for fact vectors ``facts`` [B, F]."""
        X = state_inputs(np.asarray(facts, dtype=bool), parse_instruction(instruction),
                         raw_facts=self.config.raw_facts)
        return scorer_forward(self._tensors, X)

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        facts = np.stack([o.state.facts for o in observations])
        members = self.predict_members(facts, instruction)
        phi = members.mean(0)
        if self.uncertainty == "variance":
            u = members.var(0)
        else:
            u = np.array([histogram_entropy(members[:, i]) for i in range(members.shape[1])])
        return [(float(p), float(v)) for p, v in zip(phi, u)]

    def _cache_extra(self) -> str:
        return f"{self.name}|{self.uncertainty}|{self._digest}"

    def info(self) -> dict[str, Any]:
        return {**super().info(), "checkpoint": str(self.checkpoint.path), "members": self.config.members,
                "inputs": "state facts + instruction text (parsed); no goal facts"}
