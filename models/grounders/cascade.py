"""The ``cascade`` grounder: the rules grounder first, a language model where the rules are unsure.

The rules grounder is precise where it reads (readings at confidence >= 0.95 were right 93-97%
of the time on every development set, docs/language.md) and reads few of a new person's
phrasings; the ``hf`` grounder (SmolLM2-135M and its adapter trained here) reads more of them
and is slower (seconds a text on two cores). The cascade keeps the rules' reading when it is
sure (``sure``), and its refusals of what the kitchen cannot do or what contradicts itself (the
rules read those clearly); every other text is asked of the second grounder, whose reading is
taken where it understands it, else the rules' own answer stands.

Options: ``second`` (a registry name, default ``hf``), ``second_options`` (its keyword options),
``sure`` (the rules' confidence kept without asking, default 0.95), ``threshold``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uamcts.errors import ConfigError
from uamcts.models.grounders.base import GoalGrounder, Grounding

#: refusals of the rules grounder that stand: it read the request and it cannot be done
DEFINITE_REFUSALS = ("the kitchen cannot do this", "the goal contradicts itself")


class CascadeGrounder(GoalGrounder):
    """``rules``, then ``second`` where the rules are unsure (see the module docstring)."""

    name = "cascade"

    def __init__(self, *, second: str = "hf", second_options: dict | None = None, sure: float = 0.95,
                 **kw: Any):
        super().__init__(**kw)
        from uamcts.models.grounders.rules import RulesGrounder

        if second in ("cascade", "rules"):
            raise ConfigError(f"option 'second' must be another grounder than {second!r}")
        if isinstance(sure, bool) or not isinstance(sure, (int, float)) or not 0.0 <= float(sure) <= 1.0:
            raise ConfigError(f"option 'sure' must be a number in [0, 1], got {sure!r}")
        if second_options is not None and not isinstance(second_options, dict):
            raise ConfigError(f"option 'second_options' must be a dict, got {second_options!r}")
        from uamcts.models.grounders.base import grounder_class
        from uamcts.models.options import check_options

        self.sure = float(sure)
        self.first = RulesGrounder(threshold=self.threshold, cache_size=0)
        check_options("grounder", second, grounder_class(second), second_options or {})
        self._second_spec = (second, dict(second_options or {}))
        self._second: GoalGrounder | None = None
        self.asked = 0  # texts the second grounder was asked

    @property
    def second(self) -> GoalGrounder:
        """Built when first asked: a language model takes half a minute to load, and the rules
        are sure of every built-in task's own instruction."""
        if self._second is None:
            from uamcts.models.grounders.base import make_grounder

            name, options = self._second_spec
            self._second = make_grounder(name, threshold=self.threshold, **options)
        return self._second

    def _cache_extra(self) -> str:
        name, options = self._second_spec
        return f"{super()._cache_extra()}|{self.sure}|{name}|{sorted(options.items())!r}"

    def info(self) -> dict[str, Any]:
        name, options = self._second_spec
        return {**super().info(), "sure": self.sure, "second": name, "second_options": options}

    def usage(self) -> dict[str, Any]:
        out = {**super().usage(), "second_asked": self.asked}
        if self._second is not None:
            out["second"] = self._second.usage()
        return out

    def _ground(self, instruction: str, facts: np.ndarray | None) -> Grounding:
        first = self.first._ground(instruction, facts)
        if first.goal is not None and first.confidence >= self.sure:
            return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)
        if first.goal is None and first.reason.startswith(DEFINITE_REFUSALS):
            return Grounding(None, 0.0, "cascade:rules", reason=first.reason)
        self.asked += 1
        second = self.second.ground(instruction, facts)
        if second.understood(self.threshold):
            return Grounding(second.goal, second.confidence, f"cascade:{second.grounder}",
                             reason=second.reason)
        return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)

    def close(self) -> None:
        if self._second is not None:
            self._second.close()
        super().close()


__all__ = ["CascadeGrounder", "DEFINITE_REFUSALS"]
