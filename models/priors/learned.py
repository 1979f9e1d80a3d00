"""The ``learned`` action prior: a small network trained here on the task family (never T1-T5).

It reads the State's facts and the instruction text (through
:func:`uamcts.models.scorers.task_text.parse_instruction`: template, object, target from the
words, never the task's goal literals or plans) and scores every action of the vocabulary from
its verb, its index and its relations to the parsed roles, the robot and the doors
(:func:`uamcts.models.scorers.learned_features.action_inputs`); trained by cross-entropy on the
A* expert's next action along the training tasks' plans and replanned perturbed states.

P(a) = softmax(logits / ``temperature``) averaged over the ensemble members, restricted to the
candidate actions; a candidate whose text is not a vocabulary action gets the least probability
among the known ones. The base class then mixes with uniform (``mix``) and gives u_pi = entropy.

``make_prior("learned")`` loads the shipped ``models/checkpoints/prior_learned/``;
``make_prior("learned", checkpoint=PATH)`` another one (``uamcts train-prior --out PATH``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uamcts.errors import ConfigError
from uamcts.models.observation import Observation
from uamcts.models.priors.base import Prior
from uamcts.scenes.vocabulary import ACTIONS

_TEXT_INDEX = {a.text: a.index for a in ACTIONS}
_TEXT_INDEX.update({a.name: a.index for a in ACTIONS})


def checkpoint_action_probabilities(checkpoint, facts: np.ndarray, instruction: str,
                                    temperature: float = 1.0) -> np.ndarray:
    """P(a) float[B, NA] of a prior checkpoint (a ``LearnedCheckpoint``, also one in memory, as
    DAgger rolls out) for fact vectors [B, F]: softmax(logits / temperature), member mean."""
    from uamcts.models.scorers.learned_features import action_inputs, state_inputs
    from uamcts.models.scorers.learned_net import prior_forward
    from uamcts.models.scorers.task_text import parse_instruction

    cfg = checkpoint.config
    facts = np.asarray(facts, dtype=bool).reshape(-1, np.asarray(facts).shape[-1])
    spec = parse_instruction(instruction)
    X = state_inputs(facts, spec, raw_facts=cfg.raw_facts)
    A = action_inputs(facts, spec, action_onehot=cfg.action_onehot)
    lg = prior_forward(checkpoint.tensors, X, A) / temperature
    p = np.exp(lg - lg.max(-1, keepdims=True))
    return (p / p.sum(-1, keepdims=True)).mean(0)


class LearnedPrior(Prior):
    """See the module docstring."""

    name = "learned"

    def __init__(self, *, checkpoint=None, temperature: float = 1.0, **kw: Any):
        super().__init__(**kw)
        from uamcts.models.scorers.learned_net import load_checkpoint

        if temperature <= 0:
            raise ConfigError("temperature must be > 0")
        self.temperature = float(temperature)
        self.checkpoint = load_checkpoint(checkpoint, kind="prior")
        self.config = self.checkpoint.config
        self._digest = str(self.checkpoint.meta.get("tensors_sha256", ""))[:16]

    def action_probabilities(self, facts: np.ndarray, instruction: str) -> np.ndarray:
        """float64[B, NA] over the whole vocabulary (no uniform mix) for fact vectors [B, F]."""
        return checkpoint_action_probabilities(self.checkpoint, facts, instruction, self.temperature)

    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        full = self.action_probabilities(obs.state.facts[None], instruction)[0]
        idx = [_TEXT_INDEX.get(t, -1) for t in texts]
        known = [full[i] for i in idx if i >= 0]
        floor = min(known) if known else 1.0
        return np.array([full[i] if i >= 0 else floor for i in idx], dtype=np.float64)

    def _cache_extra(self) -> str:
        return f"learned|{self._digest}|{self.temperature}"

    def info(self) -> dict:
        return {**super().info(), "checkpoint": str(self.checkpoint.path), "members": self.config.members,
                "temperature": self.temperature,
                "inputs": "state facts + instruction text (parsed); no goal facts or plans"}
