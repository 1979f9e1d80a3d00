"""The small protocols the planner searches over, and trivial implementations of them.

States are opaque to the planner. It only needs a hashable *key* when transpositions, subtree
reuse or caching are switched on: by default ``state.key`` if the state has one (the kitchen
:class:`uamcts.domain.state.State` has the packed fact vector), else the state itself if it is
hashable; pass ``state_key=`` to :class:`uamcts.planner.Planner` to choose another one.

All calls are batched: a sequence of B states in, arrays of B values out. Arrays may be numpy
arrays or plain sequences of numbers; lengths are checked and a mismatch raises
:class:`ProtocolError`.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from uamcts.errors import UamctsError

StateKey = Callable[[Any], Hashable]


class ProtocolError(UamctsError, ValueError):
    """A model given to the planner broke its contract (wrong lengths, bad probabilities, ...)."""


@runtime_checkable
class WorldModel(Protocol):
    """Imagines the effect of actions. ``num_actions`` (A) is fixed; actions are ints in [0, A)."""

    num_actions: int

    def step(self, states: Sequence[Any], actions: np.ndarray) -> tuple[Sequence[Any], Any, Any]:
        """Batched transition: ``(next_states[B], p_success[B] in [0, 1], u_wm[B] >= 0)``.

        ``p_success`` is the model's probability that the action is feasible and succeeds; an
        imagined failure ends (or penalises) the imagined trajectory, see
        ``PlannerConfig.feasibility``. ``u_wm`` is its uncertainty (e.g. ensemble disagreement).
        """
        ...


@runtime_checkable
class TaskModel(Protocol):
    """Reward and termination of the task being planned for (may be the world model itself).

    Optional methods, looked up with ``getattr``: ``is_goal(states) -> bool[B]`` (terminal states
    that achieve the task; default: terminal with reward > 0) and
    ``legal_mask(states) -> bool[B, A]`` (actions worth considering; default: all).
    """

    def reward(self, states: Sequence[Any], actions: np.ndarray,
               next_states: Sequence[Any]) -> Any:
        """Task reward r(s, a, s') of B transitions."""
        ...

    def is_terminal(self, states: Sequence[Any]) -> Any:
        """bool[B]: the episode ends in these states (goal reached or failed for good)."""
        ...


@runtime_checkable
class ProgressScorer(Protocol):
    """Progress Phi(s) in [0, 1] towards the task and its uncertainty.

    The task (its text, goal image, ...) is bound to the scorer when it is created, so that the
    planner stays task-agnostic: ``OracleScorer(task)``, ``VLMScorer(task, backend)``, ...
    """

    def score(self, states: Sequence[Any]) -> tuple[Any, Any]:
        """``(phi[B] in [0, 1], u_vlm[B] >= 0)``."""
        ...


@runtime_checkable
class Prior(Protocol):
    """The action prior P(a|s) (an LLM in the paper) and its uncertainty.

    ``u_pi`` is the entropy of the distribution; the built-in priors return the *normalised*
    entropy H(P)/log(A) in [0, 1], so that lambda_pi is comparable across action counts. An
    optional batched ``distributions(states) -> (probs[B, A], u_pi[B])`` is used when present.
    """

    def distribution(self, state: Any) -> tuple[Any, float]:
        """``(probs[A] summing to 1, u_pi >= 0)``."""
        ...


def normalised_entropy(probs: np.ndarray) -> float:
    """H(P) / log(A) in [0, 1] (0 for A = 1)."""
    p = np.asarray(probs, dtype=np.float64)
    if p.size <= 1:
        return 0.0
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum() / np.log(p.size))


class UniformPrior:
    """P(a|s) = 1/A with u_pi = 0 by default (a uniform prior carries no opinion to doubt).

    ``u_pi=None`` reports the normalised entropy of the uniform distribution instead (1.0).
    """

    def __init__(self, num_actions: int, u_pi: float | None = 0.0):
        if int(num_actions) < 1:
            raise ProtocolError(f"num_actions must be >= 1, got {num_actions}")
        self.num_actions = int(num_actions)
        self._probs = np.full(self.num_actions, 1.0 / self.num_actions)
        self._u = 1.0 if u_pi is None else float(u_pi)

    def distribution(self, state: Any) -> tuple[np.ndarray, float]:
        return self._probs, self._u


class TablePrior:
    """A prior given by a function ``state -> logits or probabilities`` (tests, hand-made priors)."""

    def __init__(self, fn: Callable[[Any], Any], logits: bool = False):
        self.fn = fn
        self.logits = logits

    def distribution(self, state: Any) -> tuple[np.ndarray, float]:
        x = np.asarray(self.fn(state), dtype=np.float64)
        if self.logits:
            x = np.exp(x - x.max())
        p = x / x.sum()
        return p, normalised_entropy(p)


class ConstantScorer:
    """Phi(s) = phi for every state with u_vlm = 0 (a planner without a scorer uses phi = 0)."""

    def __init__(self, phi: float = 0.0, u_vlm: float = 0.0):
        self.phi = float(phi)
        self.u = float(u_vlm)

    def score(self, states: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
        n = len(states)
        return np.full(n, self.phi), np.full(n, self.u)


class NullTask:
    """Reward 0 and no terminal states (progress shaping is then the only signal)."""

    def reward(self, states, actions, next_states):
        return np.zeros(len(states))

    def is_terminal(self, states):
        return np.zeros(len(states), dtype=bool)


def default_state_key(state: Any) -> Hashable:
    """``state.key`` if present, else the state itself (which must then be hashable)."""
    key = getattr(state, "key", None)
    if key is not None:
        return key
    try:
        hash(state)
    except TypeError:
        raise ProtocolError(
            f"states of type {type(state).__name__} have no .key and are not hashable; pass "
            "state_key= to the Planner to use transpositions, subtree reuse or caching") from None
    return state


__all__ = ["WorldModel", "TaskModel", "ProgressScorer", "Prior", "ProtocolError", "StateKey",
           "UniformPrior", "TablePrior", "ConstantScorer", "NullTask", "normalised_entropy",
           "default_state_key"]
