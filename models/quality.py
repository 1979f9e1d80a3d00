"""Quality report of the progress scorers and action priors on the T1-T5 expert trajectories.

The trajectories are SYMBOLIC expert plans (facts only): for each task and seed, the initial
conditions ``sample_initial(task, layout, default_rng(seed))``, the optimal A* plan to the task's
goal (:func:`uamcts.domain.astar.search`) and the States along it (``domain.step_state``;
the continuous features are zero, and no frames are rendered).

Scorers (``ScorerBackend.score`` on the whole trajectory, initial and final state included):

* ``voc``: the Spearman correlation of predicted progress with time, per trajectory, averaged
  (GVL's value-order correlation); ``mae``: the mean absolute error against
  ``task.checklist_progress``, per trajectory, averaged.
* ``voc_calibrated`` / ``mae_calibrated``: the same after per-trajectory isotonic calibration
  (:func:`~uamcts.models.scorers.calibration.calibrate_trajectory`).
* ``privileged``: from ``scorer.info()``; the ``oracle`` reads the simulator's checklist.

Priors (``PriorBackend.distribution`` over the full action vocabulary at every non-final state):

* ``expert_mass``: the mean probability of the expert's next action;
* ``top1``: the fraction of states whose most likely action is the expert's (a tie among k
  actions that include the expert's counts 1/k: the expected score under random tie-breaking,
  so the uniform prior scores 1/A);
* ``latency_ms``: the mean wall time per ``distribution`` call.

Defaults: the scorers ``oracle`` and ``learned``, the priors ``uniform``, ``embedding`` and
``learned`` (the learned models load the shipped checkpoints; they never trained on T1-T5).

The report also gives the reference values of the uniform prior (1/A) and the VOC of the true
checklist progress itself (a step function with ties, so below 1; not a ceiling: a strictly
increasing guess scores 1).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError

TRAJECTORY_LABEL = "symbolic expert plans (facts only)"
DEFAULT_PRIORS = ("uniform", "embedding", "learned")
DEFAULT_SCORERS = ("oracle", "learned")
#: priors that are skipped with a note (not an error) when their package is missing
OPTIONAL_PRIORS = ("embedding",)


@dataclass(frozen=True)
class Trajectory:
    task: Any  # uamcts.domain.tasks.Task
    seed: int
    states: tuple  # State, len(plan) + 1
    plan: tuple  # Action

    @property
    def progress(self) -> np.ndarray:
        return np.array([self.task.checklist_progress(s) for s in self.states], dtype=np.float64)


def expert_trajectories(seeds: Iterable[int], layout: str = "galley", tasks: Sequence | None = None) -> list[Trajectory]:
    """The optimal symbolic plans of T1-T5 (or ``tasks``) for each seed, with their States."""
    from uamcts.domain.rules import step_state
    from uamcts.domain.initial import check_layout, sample_initial
    from uamcts.domain.astar import search
    from uamcts.domain.tasks import TASKS

    check_layout(layout)
    out = []
    for task in TASKS if tasks is None else tasks:
        for seed in seeds:
            init = sample_initial(task, layout, np.random.default_rng(int(seed)))
            state = init.state()
            plan = search(state.facts, task.goal).plan
            states = [state]
            for k, a in enumerate(plan):
                state, violation, detail = step_state(state, a)
                if violation is not None:  # pragma: no cover - the planner's plans are valid
                    raise ConfigError(f"{task.id} seed {seed}: expert step {k} {a.name} failed: {detail}")
                states.append(state)
            if not task.is_success(states[-1]):  # pragma: no cover
                raise ConfigError(f"{task.id} seed {seed}: the expert plan does not reach the goal")
            out.append(Trajectory(task, int(seed), tuple(states), tuple(plan)))
    return out


def _check_names(kind: str, names: Sequence[str], valid: Sequence[str]) -> None:
    for n in names:
        if n not in valid:
            raise UnknownNameError(kind, n, valid)


def _mean(xs) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def evaluate_scorer(scorer, trajectories: Sequence[Trajectory], bar=None) -> dict[str, Any]:
    from uamcts.models.observation import Observation
    from uamcts.models.scorers.calibration import calibrate_trajectory, voc

    vocs, maes, cvocs, cmaes, times = [], [], [], [], []
    for tr in trajectories:
        t0 = time.perf_counter()
        phi, _u = scorer.score([Observation(s) for s in tr.states], tr.task)
        times.append((time.perf_counter() - t0) / len(tr.states))
        phi = np.asarray(phi, dtype=np.float64)
        truth = tr.progress
        cal = calibrate_trajectory(phi)
        vocs.append(voc(phi))
        maes.append(float(np.abs(phi - truth).mean()))
        cvocs.append(voc(cal))
        cmaes.append(float(np.abs(cal - truth).mean()))
        if bar is not None:
            bar.update(1)
    info = scorer.info()
    return {
        "voc": _mean(vocs),
        "mae": _mean(maes),
        "voc_calibrated": _mean(cvocs),
        "mae_calibrated": _mean(cmaes),
        "privileged": bool(info.get("privileged", False)),
        "latency_ms": 1000.0 * _mean(times),
        "trajectories": len(trajectories),
        "states": int(sum(len(t.states) for t in trajectories)),
        "info": info,
        "fallbacks": int(scorer.stats.get("fallbacks", 0)),
    }


def evaluate_prior(prior, trajectories: Sequence[Trajectory], bar=None) -> dict[str, Any]:
    from uamcts.models.observation import Observation
    from uamcts.domain.vocabulary import ACTIONS

    masses, top1, times = [], [], []
    for tr in trajectories:
        for state, a in zip(tr.states[:-1], tr.plan):
            t0 = time.perf_counter()
            probs, _u = prior.distribution(Observation(state), tr.task, ACTIONS)
            times.append(time.perf_counter() - t0)
            probs = np.asarray(probs, dtype=np.float64)
            masses.append(float(probs[a.index]))
            best = np.flatnonzero(probs >= probs.max() - 1e-12)
            top1.append(1.0 / len(best) if a.index in best else 0.0)
        if bar is not None:
            bar.update(1)
    return {
        "expert_mass": _mean(masses),
        "top1": _mean(top1),
        "latency_ms": 1000.0 * _mean(times),
        "decisions": len(masses),
        "info": prior.info(),
        "fallbacks": int(prior.stats.get("fallbacks", 0)),
        "cache_hits": int(prior.stats.get("cache_hits", 0)),
    }


def evaluate_models(
    priors: Sequence[str] = DEFAULT_PRIORS,
    scorers: Sequence[str] = DEFAULT_SCORERS,
    seeds: Iterable[int] = range(5),
    layout: str = "galley",
    *,
    prior_options: Mapping[str, Mapping[str, Any]] | None = None,
    scorer_options: Mapping[str, Mapping[str, Any]] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The quality report (see the module docstring) as a JSON-ready dict.

    Unknown prior or scorer names raise :class:`UnknownNameError` before any work. A prior in
    :data:`OPTIONAL_PRIORS` whose package is missing is reported as ``{"skipped": reason}``.
    """
    from uamcts.models.priors import PRIOR_NAMES, make_prior
    from uamcts.models.scorers import SCORER_NAMES, make_scorer
    from uamcts.models.scorers.calibration import voc
    from uamcts.domain.vocabulary import ACTIONS

    priors, scorers, seeds = list(priors), list(scorers), [int(s) for s in seeds]
    _check_names("prior", priors, PRIOR_NAMES)
    _check_names("scorer", scorers, SCORER_NAMES)
    if not seeds:
        raise ConfigError("at least one seed is needed")
    prior_options = dict(prior_options or {})
    scorer_options = dict(scorer_options or {})

    t0 = time.perf_counter()
    trajectories = expert_trajectories(seeds, layout)
    build_s = time.perf_counter() - t0
    n = len(trajectories)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n * (len(priors) + len(scorers)), desc="eval-models", unit="traj", file=sys.stderr)

    scorer_out: dict[str, Any] = {}
    for name in scorers:
        if bar is not None:
            bar.set_postfix_str(f"scorer {name}")
        with make_scorer(name, **scorer_options.get(name, {})) as scorer:
            scorer_out[name] = evaluate_scorer(scorer, trajectories, bar)

    prior_out: dict[str, Any] = {}
    for name in priors:
        if bar is not None:
            bar.set_postfix_str(f"prior {name}")
        try:
            prior = make_prior(name, **prior_options.get(name, {}))
        except (ImportError, ConfigError, BackendError) as e:
            if name not in OPTIONAL_PRIORS or isinstance(e, UnknownNameError):
                raise
            prior_out[name] = {"skipped": f"{type(e).__name__}: {e}"}
            if bar is not None:
                bar.update(n)
            continue
        with prior:
            prior_out[name] = evaluate_prior(prior, trajectories, bar)
    if bar is not None:
        bar.close()

    lengths = [len(t.plan) for t in trajectories]
    return {
        "trajectories": TRAJECTORY_LABEL,
        "scorers": scorer_out,
        "priors": prior_out,
        "reference": {
            "uniform_expert_mass": 1.0 / len(ACTIONS),
            "uniform_top1": 1.0 / len(ACTIONS),
            "checklist_voc": _mean([voc(t.progress) for t in trajectories]),
            "note": "checklist_voc: the VOC of the true checklist progress itself (a step function "
                    "with ties, so below 1; a reference, not a ceiling)",
        },
        "config": {
            "tasks": sorted({t.task.id for t in trajectories}),
            "seeds": seeds,
            "layout": layout,
            "trajectories": n,
            "plan_lengths": {"min": int(min(lengths)), "mean": float(np.mean(lengths)), "max": int(max(lengths))},
            "states": int(sum(len(t.states) for t in trajectories)),
            "decisions": int(sum(lengths)),
            "actions": len(ACTIONS),
            "planner": "A* (uamcts.domain.astar.search)",
            "features": "zero (symbolic States, no frames)",
            "priors": priors,
            "scorers": scorers,
            "build_s": build_s,
            "elapsed_s": time.perf_counter() - t0,
        },
    }


def summary_lines(result: Mapping[str, Any]) -> list[str]:
    """A human-readable table of :func:`evaluate_models`' result."""
    cfg = result["config"]
    lines = [
        f"trajectories: {result['trajectories']}: {cfg['trajectories']} ({', '.join(cfg['tasks'])} x seeds "
        f"{cfg['seeds']}, layout {cfg['layout']}), {cfg['states']} states, {cfg['decisions']} decisions",
        f"checklist progress VOC (reference): {result['reference']['checklist_voc']:.3f}",
        "",
        f"{'scorer':<24}{'VOC':>8}{'MAE':>8}{'VOC cal':>9}{'MAE cal':>9}",
    ]
    for name, r in result["scorers"].items():
        label = f"{name} (privileged)" if r["privileged"] else name
        lines.append(f"{label:<24}{r['voc']:>8.3f}{r['mae']:>8.3f}{r['voc_calibrated']:>9.3f}{r['mae_calibrated']:>9.3f}")
    lines += ["", f"{'prior':<24}{'mass':>8}{'top1':>8}{'ms/call':>9}"]
    for name, r in result["priors"].items():
        if "skipped" in r:
            lines.append(f"{name:<24}skipped: {r['skipped']}")
        else:
            lines.append(f"{name:<24}{r['expert_mass']:>8.4f}{r['top1']:>8.3f}{r['latency_ms']:>9.2f}")
    lines.append(f"{'(uniform reference)':<24}{result['reference']['uniform_expert_mass']:>8.4f}")
    return lines


__all__ = [
    "DEFAULT_PRIORS",
    "DEFAULT_SCORERS",
    "TRAJECTORY_LABEL",
    "Trajectory",
    "evaluate_models",
    "evaluate_prior",
    "evaluate_scorer",
    "expert_trajectories",
    "summary_lines",
]
