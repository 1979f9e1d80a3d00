"""The ``learned`` action prior: a small network trained here on the task family (never T1-T5).

It reads the State's facts and the goal the agent understood from the instruction (the task
view's ``understood_goal``; given only a text, the ``rules`` grounder's reading of it; never a
task's own goal literals or plans). A goal of several objects is read one object goal at a time:
the first whose literals do not hold yet, as the (template, object, target) of the single-object
family the network was trained on
(:func:`uamcts.models.scorers.task_text.active_spec`). It scores every action of the vocabulary from
its verb, its index and its relations to the parsed roles, the robot and the doors
(:func:`uamcts.models.learned.features.action_inputs`); trained by cross-entropy on the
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

from uamcts.errors import BackendError, ConfigError
from uamcts.models.observation import Observation
from uamcts.models.priors.base import PriorBackend
from uamcts.domain.vocabulary import ACTIONS

_TEXT_INDEX = {a.text: a.index for a in ACTIONS}
_TEXT_INDEX.update({a.name: a.index for a in ACTIONS})


def checkpoint_action_probabilities(checkpoint, facts: np.ndarray, instruction: str,
                                    temperature: float = 1.0, goal=None) -> np.ndarray:
    """P(a) float[B, NA] of a prior checkpoint (a ``LearnedCheckpoint``, also one in memory, as
    DAgger rolls out) for fact vectors [B, F]: softmax(logits / temperature), member mean.

    ``goal``: the understood goal (each state reads its active object goal); None: the
    instruction's parse (the single-object family's training tasks, where both agree)."""
    from uamcts.models.learned.features import action_inputs, state_inputs
    from uamcts.models.learned.network import prior_forward
    from uamcts.models.scorers.task_text import active_spec, parse_instruction

    cfg = checkpoint.config
    facts = np.asarray(facts, dtype=bool).reshape(-1, np.asarray(facts).shape[-1])
    if goal is None:
        groups = {parse_instruction(instruction): np.arange(len(facts))}
    else:
        by_spec: dict = {}
        for i, f in enumerate(facts):
            by_spec.setdefault(active_spec(goal, f)[0], []).append(i)
        groups = {spec: np.array(idx) for spec, idx in by_spec.items()}
    out = np.empty((len(facts), len(ACTIONS)))
    for spec, idx in groups.items():
        X = state_inputs(facts[idx], spec, raw_facts=cfg.raw_facts)
        A = action_inputs(facts[idx], spec, action_onehot=cfg.action_onehot)
        lg = prior_forward(checkpoint.tensors, X, A) / temperature
        p = np.exp(lg - lg.max(-1, keepdims=True))
        out[idx] = (p / p.sum(-1, keepdims=True)).mean(0)
    return out


class LearnedPrior(PriorBackend):
    """See the module docstring."""

    name = "learned"

    def __init__(self, *, checkpoint=None, temperature: float = 1.0, **kw: Any):
        super().__init__(**kw)
        from uamcts.models.learned.network import load_checkpoint

        if temperature <= 0:
            raise ConfigError("temperature must be > 0")
        self.temperature = float(temperature)
        self.checkpoint = load_checkpoint(checkpoint, kind="prior")
        self.config = self.checkpoint.config
        self._digest = str(self.checkpoint.meta.get("tensors_sha256", ""))[:16]

    def action_probabilities(self, facts: np.ndarray, instruction: str, goal=None) -> np.ndarray:
        """float64[B, NA] over the whole vocabulary (no uniform mix) for fact vectors [B, F];
        ``goal`` the understood goal (None: the rules grounder's reading of ``instruction``)."""
        from uamcts.models.scorers.task_text import understood_goal

        if goal is None:
            goal = understood_goal(instruction)
        return checkpoint_action_probabilities(self.checkpoint, facts, instruction, self.temperature,
                                               goal=goal)

    def distribution(self, observation, task, actions):
        from uamcts.models.scorers.task_text import understood_goal

        # the goal of this call: read by _probabilities and part of the cache key
        self._goal = understood_goal(task)
        return super().distribution(observation, task, actions)

    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        goal = getattr(self, "_goal", None)
        if goal is None:
            from uamcts.models.scorers.task_text import understood_goal

            goal = understood_goal(instruction)
        if goal is None:
            err = BackendError("the learned prior reads a goal; none was understood")
            err.kind = "no_goal"
            raise err
        full = self.action_probabilities(obs.state.facts[None], instruction, goal)[0]
        idx = [_TEXT_INDEX.get(t, -1) for t in texts]
        known = [full[i] for i in idx if i >= 0]
        floor = min(known) if known else 1.0
        return np.array([full[i] if i >= 0 else floor for i in idx], dtype=np.float64)

    def _cache_extra(self) -> str:
        from uamcts.models.scorers.task_text import goal_label

        return f"learned|{self._digest}|{self.temperature}|{goal_label(getattr(self, '_goal', None))}"

    def info(self) -> dict:
        return {**super().info(), "checkpoint": str(self.checkpoint.path), "members": self.config.members,
                "temperature": self.temperature,
                "inputs": "state facts + the understood goal (one object goal at a time); "
                          "never the task's goal facts or plans"}
