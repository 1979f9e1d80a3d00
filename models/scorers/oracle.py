"""The ``oracle`` progress scorer: PRIVILEGED checklist progress plus a calibrated noise model.

It reads the task's checklist progress from the simulator's facts (``task.checklist_progress
(state)``: the fraction of the ordered checklist done, never the exact distance to the goal) and
adds noise, so that it stands in for a real VLM without one. Every result that uses it must say
so: its ``label`` is ``"oracle (privileged)"`` and ``info()["privileged"]`` is True.

Noise model (deterministic per state and task, so the same state always reads the same)::

    sd    = noise * (1 + hidden_gain * hidden_fraction(state))
    phi   = clip(progress + sd * z, 0, 1),   z ~ N(0, 1) seeded by (seed, state key, task)
    u_vlm = the variance (or the entropy) of clip(N(progress, sd**2), 0, 1) rounded to the
            11 bins 0, 0.1, ..., 1: it grows with sd and stays within [0, 0.25] (or [0, log 11])

``hidden_fraction`` is the fraction of the task's relevant objects that the camera cannot see:
inside a closed container (the fridge, a drawer, the microwave, the cabinet: behind a door).
The relevant objects are ``task.relevant_objects`` where the task has it; else the object
arguments of the task's goal literals or checklist items; else the objects the instruction
names.

Default strength: :data:`DEFAULT_NOISE` gives a mean value-order correlation (VOC) of about 0.54
on synthetic monotone checklist trajectories (:func:`synthetic_trajectories`), the figure GVL
with Gemini-2.5-Pro reached on Open X-Embodiment. This is a PROVISIONAL calibration: it is to be
redone against the kitchen's expert trajectories (:func:`calibrate_noise`) once they exist;
hidden objects will lower the VOC there.
"""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError
from uamcts.models.observation import Observation
from uamcts.models.scorers.base import BINS, ScorerBackend, distribution_stats
from uamcts.models.scorers.calibration import voc
from uamcts.domain.state import State
from uamcts.domain.vocabulary import OBJECT_INDEX, OBJECTS, OPENABLES

#: The published VOC the default noise is set to match (GVL, Gemini-2.5-Pro, Open X-Embodiment).
TARGET_VOC = 0.54
#: Noise sd at which the mean VOC on :func:`synthetic_trajectories` is about TARGET_VOC
#: (bisection over 2000 trajectories gave 0.453).
SYNTHETIC_NOISE = 0.45
#: The default: the noise at which the VOC along the T1-T5 expert trajectories (symbolic expert
#: plans, seeds 0-4, galley) is about TARGET_VOC, measured with
#: ``uamcts eval-models --seeds 0-4 --scorer-options '{"oracle": {"noise": X}}'``:
#: 0.20 -> 0.636, 0.25 -> 0.535, 0.30 -> 0.465. Real kitchen states hide objects behind doors,
#: which the hidden-object gain makes noisier, so less base noise is needed than on synthetic
#: trajectories.
DEFAULT_NOISE = 0.25
DEFAULT_HIDDEN_GAIN = 1.0

_OPENABLE_NAMES = tuple(r.name for r in OPENABLES)
_ARG_RE = re.compile(r"\(([^)]*)\)")


def hidden_objects(state: State, objects: Iterable[str]) -> list[str]:
    """The objects among ``objects`` that are inside a closed container."""
    out = []
    for o in objects:
        for r in _OPENABLE_NAMES:
            if state.holds("in", o, r) and not state.holds("open", r):
                out.append(o)
                break
    return out


def _names_in(item: Any) -> list[str]:
    """Object names among the arguments of a literal: "in(mug,cabinet)", a Fact, a tuple..."""
    args: Iterable[str]
    if hasattr(item, "true") or hasattr(item, "false"):  # a Goal or a checklist Subgoal
        lits = tuple(getattr(item, "true", ()) or ()) + tuple(getattr(item, "false", ()) or ())
        return [n for lit in lits for n in _names_in(lit)]
    if isinstance(item, str):
        m = _ARG_RE.search(item)
        args = m.group(1).split(",") if m else [item]
    elif hasattr(item, "args"):
        args = [str(a) for a in item.args]
    elif hasattr(item, "fact"):
        return _names_in(item.fact)
    elif isinstance(item, (tuple, list)):
        args = [str(a) for a in item]
    else:
        return _names_in(str(item))
    return [a.strip() for a in args if a.strip() in OBJECT_INDEX]


def relevant_objects(task: object) -> tuple[str, ...]:
    """The task's relevant objects (see the module docstring for the order of sources)."""
    given = getattr(task, "relevant_objects", None)
    if given is not None:
        names = tuple(dict.fromkeys(given() if callable(given) else given))
        unknown = [n for n in names if n not in OBJECT_INDEX]
        if unknown:
            raise ConfigError(f"relevant_objects names unknown objects: {unknown}")
        return names
    found: list[str] = []
    for attr in ("goal", "goals", "goal_literals", "checklist"):
        items = getattr(task, attr, None)
        if items is None or isinstance(items, str):
            continue
        if hasattr(items, "true") or hasattr(items, "false"):
            found += _names_in(items)
            continue
        try:
            for it in items:
                found += _names_in(it)
        except TypeError:
            continue
    if not found:
        text = getattr(task, "instruction", "") or ""
        low = text.lower()
        for o in OBJECTS:
            noun = o.text.removeprefix("the ")
            if re.search(rf"\b{re.escape(noun)}\b", low):
                found.append(o.name)
        # "the bread slice" also matches "bread": keep the longest names only
        found = [n for n in found if not any(m != n and m.startswith(n + "_") for m in found)]
    return tuple(dict.fromkeys(found))


def _unit_normal(*parts: bytes) -> float:
    h = hashlib.blake2b(b"\x1f".join(parts), digest_size=8).digest()
    return float(np.random.default_rng(int.from_bytes(h, "little")).standard_normal())


def noisy_progress(progress: float, sd: float, z: float) -> float:
    return float(np.clip(progress + sd * z, 0.0, 1.0))


def binned_noise(progress: float, sd: float) -> tuple[float, float]:
    """Variance and entropy (nats) of clip(N(progress, sd^2), 0, 1) rounded to the 11 bins."""
    if sd <= 0:
        return 0.0, 0.0
    from scipy.stats import norm

    edges = np.concatenate([[-np.inf], (BINS[:-1] + BINS[1:]) / 2, [np.inf]])
    p = np.diff(norm.cdf(edges, loc=progress, scale=sd))
    _, var, ent = distribution_stats(p, BINS)
    return var, ent


class OracleScorer(ScorerBackend):
    """Privileged checklist progress plus noise; see the module docstring."""

    name = "oracle"
    privileged = True
    NUMBER_OPTIONS = {"noise": (False, 0.0, math.inf), "hidden_gain": (False, 0.0, math.inf)}

    def __init__(
        self,
        *,
        noise: float = DEFAULT_NOISE,
        hidden_gain: float = DEFAULT_HIDDEN_GAIN,
        seed: int = 0,
        **kw: Any,
    ):
        super().__init__(**kw)
        if noise < 0 or hidden_gain < 0:
            raise ConfigError("noise and hidden_gain must be >= 0")
        self.noise = float(noise)
        self.hidden_gain = float(hidden_gain)
        self.seed = int(seed)

    def noise_sd(self, state: State, task: object) -> float:
        objs = relevant_objects(task)
        frac = len(hidden_objects(state, objs)) / len(objs) if objs else 0.0
        return self.noise * (1.0 + self.hidden_gain * frac)

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        fn = getattr(task, "checklist_progress", None)
        if not callable(fn):
            raise ConfigError("the oracle scorer needs a task with checklist_progress(state)")
        out: list[tuple[float, float] | BackendError] = []
        seed = str(self.seed).encode()
        for obs in observations:
            progress = float(fn(obs.state))
            if not 0.0 <= progress <= 1.0:
                out.append(BackendError(f"checklist_progress returned {progress}, not in [0, 1]"))
                continue
            sd = self.noise_sd(obs.state, task)
            z = _unit_normal(seed, obs.state.key, instruction.encode())
            var, ent = binned_noise(progress, sd)
            u = var if self.uncertainty == "variance" else ent
            out.append((noisy_progress(progress, sd, z), u))
        return out

    def _cache_extra(self) -> str:
        return f"oracle|{self.noise}|{self.hidden_gain}|{self.seed}|{self.uncertainty}"

    def info(self) -> dict[str, Any]:
        return {**super().info(), "noise": self.noise, "hidden_gain": self.hidden_gain, "seed": self.seed,
                "target_voc": TARGET_VOC}


# -- calibration of the noise strength ----------------------------------------------------------


def synthetic_trajectories(
    n: int = 500, *, rng: np.random.Generator | None = None, min_len: int = 10, max_len: int = 30,
    min_items: int = 3, max_items: int = 6,
) -> list[np.ndarray]:
    """Monotone checklist progress along ``n`` synthetic expert trajectories.

    Each has 10-30 steps and 3-6 checklist items completed at distinct random steps after the
    first; progress is the fraction of items done (a step function from 0 to 1).
    """
    rng = rng or np.random.default_rng(0)
    out = []
    for _ in range(n):
        t_len = int(rng.integers(min_len, max_len + 1))
        k = int(rng.integers(min_items, max_items + 1))
        done_at = np.sort(rng.choice(np.arange(1, t_len), size=min(k, t_len - 1), replace=False))
        t = np.arange(t_len)
        out.append((t[:, None] >= done_at[None, :]).sum(1) / len(done_at))
    return out


def simulated_voc(
    noise: float, trajectories: Sequence[np.ndarray], *, rng: np.random.Generator | None = None,
    sd_of: Callable[[int, int], float] | None = None,
) -> float:
    """Mean VOC of the oracle's noise model (sd ``noise``) over true-progress trajectories."""
    rng = rng or np.random.default_rng(1)
    vocs = []
    for j, p in enumerate(trajectories):
        sd = np.array([sd_of(j, i) if sd_of else noise for i in range(len(p))])
        y = np.clip(p + sd * rng.standard_normal(len(p)), 0.0, 1.0)
        vocs.append(voc(y))
    return float(np.mean(vocs))


def calibrate_noise(
    trajectories: Sequence[np.ndarray], target: float = TARGET_VOC, *, lo: float = 0.0, hi: float = 2.0,
    iters: int = 20, seed: int = 1,
) -> float:
    """The noise sd whose mean VOC over ``trajectories`` is ``target`` (bisection).

    Pass the true checklist progress along the kitchen's expert trajectories to redo the
    default calibration.
    """
    for _ in range(iters):
        mid = (lo + hi) / 2
        v = simulated_voc(mid, trajectories, rng=np.random.default_rng(seed))
        lo, hi = (mid, hi) if v > target else (lo, mid)
    return (lo + hi) / 2
