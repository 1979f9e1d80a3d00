"""How well the agent's belief tracks the simulator: the figures of ``uamcts eval-perception``.

The expert's plan (from the simulator's facts, so that every episode takes the same actions
whatever the belief) is executed in physics while the state estimator follows on the robot's
cameras. After the survey and after every primitive the belief is compared with the facts read
from physics (the referee's):

* ``fact_accuracy``: the share of facts right, over all facts and steps (and per kind: what
  the cameras show, odometry, memory);
* ``exact_match``: the share of steps whose whole fact vector is right;
* ``task_facts_exact_match``: the share of steps whose facts named by the task's goal are all
  right;
* ``position_error_m``: the median distance between believed and true object positions (objects
  that exist), and ``joint_error`` for door, drawer and control openings;
* ``latency_ms``: one capture of both cameras plus the network, per step (median and 90th
  percentile), on this machine;
* ``voc``: the GVL-style value-order correlation of the frames scorer (``--scorer frames``) on
  each episode's real frames after every step, beside the fact-based ``learned`` scorer's on the
  simulator's states of the same steps (Spearman's rank correlation of the predicted progress
  with time; a per-frame scorer does not see the order, so shuffling the frames changes
  nothing).
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from uamcts.domain.state import FEATURE_INDEX
from uamcts.domain.vocabulary import APPLIANCES, FACT_INDEX, FACTS, OBJECTS, OPENABLES


def _goal_indices(goal) -> list[int]:
    return [FACT_INDEX[k] for k in list(goal.true) + list(goal.false)]


def voc(phi, t) -> float:
    """Spearman's rank correlation of predicted progress with time (0 for fewer than 3 frames
    or a constant prediction)."""
    from scipy.stats import spearmanr

    phi = np.asarray(phi)
    if len(phi) < 3 or np.all(phi == phi[0]):
        return 0.0
    return float(spearmanr(phi, t).statistic)


def run_episode(model, task_id: str, seed: int, layout: str, robot: str, scorers=None) -> dict:
    """One expert episode tracked by the estimator: per-step comparisons as plain arrays."""
    from uamcts.models.perception.estimator import StateEstimator
    from uamcts.domain.astar import PlanningError, search
    from uamcts.sim.cameras import RobotCameras
    from uamcts.sim.kitchen import KitchenConfig
    from uamcts.skills.physics_world import PhysicsWorld

    world = PhysicsWorld(KitchenConfig(layout=layout, robot=robot))
    truth = world.reset(task_id, seed)
    cams = RobotCameras(world.kitchen, model.size)
    est = StateEstimator(model, cams, world.kitchen)
    t0 = time.perf_counter()
    belief = est.reset()
    survey_s = time.perf_counter() - t0
    goal_idx = _goal_indices(world.task.goal)
    steps = [(belief, truth)]
    update_s = []
    captures = []
    try:
        plan = search(truth.facts, world.task.goal).plan
    except PlanningError:
        plan = []
    for a in plan:
        truth, outcome = world.step(a.index)
        t1 = time.perf_counter()
        belief = est.update(a.index, bool(outcome.success))
        update_s.append(time.perf_counter() - t1)
        steps.append((belief, truth))
        captures.append((est.last_frames, truth))
        if not outcome.success:
            break
    vocs = None
    if scorers is not None and len(captures) >= 3:
        from uamcts.models.observation import Observation

        frames_scorer, facts_scorer = scorers
        task = world.task
        obs = [Observation(t, frames=f, frames_id=f"eval:{i}") for i, (f, t) in enumerate(captures)]
        phi_frames, _ = frames_scorer.score(obs, task)
        phi_facts, _ = facts_scorer.score([Observation(t) for _, t in captures], task)
        order = np.arange(len(captures))
        vocs = {"frames": voc(phi_frames, order), "facts": voc(phi_facts, order)}
    cams.close()
    world.close()
    right = np.array([b.facts == t.facts for b, t in steps])  # [steps, facts]
    pos_err, joint_err = [], []
    for b, t in steps:
        for o in OBJECTS:
            i = FEATURE_INDEX[f"{o.name}.x"]
            if o.slice_of is None or t.facts[FACT_INDEX[f"sliced({o.slice_of})"]]:
                pos_err.append(float(np.linalg.norm(b.features[i:i + 3] - t.features[i:i + 3])))
        for n in [f"{r.name}.joint" for r in OPENABLES] + [f"{a.name}.control" for a in APPLIANCES]:
            joint_err.append(abs(float(b.features[FEATURE_INDEX[n]] - t.features[FEATURE_INDEX[n]])))
    return {"task": task_id, "seed": seed, "layout": layout, "robot": robot,
            "right": right, "goal": goal_idx, "pos_err": pos_err, "joint_err": joint_err,
            "perceive_s": list(est.perceive_seconds), "update_s": update_s, "survey_s": survey_s,
            "voc": vocs}


def summarise(episodes: list[dict]) -> dict:
    from uamcts.models.perception.labels import FACT_KINDS

    right = np.concatenate([e["right"] for e in episodes])
    kinds = np.array(FACT_KINDS)
    task_ok = np.concatenate([e["right"][:, e["goal"]].all(axis=1) for e in episodes])
    wrong = Counter()
    for i in np.flatnonzero((~right).any(axis=0)):
        wrong[FACTS[i].key] = int((~right[:, i]).sum())
    lat = np.array([s for e in episodes for s in e["perceive_s"]]) * 1000
    upd = np.array([s for e in episodes for s in e["update_s"]]) * 1000
    return {
        "episodes": len(episodes), "steps": int(len(right)),
        "fact_accuracy": float(right.mean()),
        "fact_accuracy_by_kind": {k: float(right[:, kinds == k].mean()) for k in sorted(set(FACT_KINDS))},
        "exact_match": float(right.all(axis=1).mean()),
        "task_facts_exact_match": float(task_ok.mean()),
        "position_error_m": float(np.median([x for e in episodes for x in e["pos_err"]])),
        "joint_error": float(np.median([x for e in episodes for x in e["joint_err"]])),
        "latency_ms": {"perceive_median": float(np.median(lat)) if len(lat) else None,
                       "perceive_p90": float(np.percentile(lat, 90)) if len(lat) else None,
                       "update_median": float(np.median(upd)) if len(upd) else None,
                       "survey_median_s": float(np.median([e["survey_s"] for e in episodes]))},
        "most_wrong_facts": dict(wrong.most_common(12)),
        "voc": ({"frames_scorer": float(np.mean([e["voc"]["frames"] for e in episodes if e["voc"]])),
                 "learned_scorer_on_true_facts": float(np.mean([e["voc"]["facts"] for e in episodes
                                                                if e["voc"]]))}
                if any(e["voc"] for e in episodes) else None),
        "per_episode": [{"task": e["task"], "seed": e["seed"], "layout": e["layout"],
                         "exact_match": float(e["right"].all(axis=1).mean()),
                         "task_facts_exact_match": float(e["right"][:, e["goal"]].all(axis=1).mean())}
                        for e in episodes],
    }


def _work(args) -> dict:
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from uamcts.models.perception.model import PerceptionModel
    from uamcts.threads import limit_for_this_process

    limit_for_this_process(1)
    checkpoint, task, seed, layout, robot, frames_checkpoint = args
    global _MODEL, _SCORERS
    if _MODEL is None or _MODEL[0] != checkpoint:
        _MODEL = (checkpoint, PerceptionModel.load(checkpoint))
    if frames_checkpoint is not None and _SCORERS is None:
        from uamcts.models.scorers import make_scorer

        _SCORERS = (make_scorer("frames", checkpoint=frames_checkpoint or None),
                    make_scorer("learned"))
    return run_episode(_MODEL[1], task, seed, layout, robot,
                       _SCORERS if frames_checkpoint is not None else None)


_MODEL = None
_SCORERS = None


def evaluate_perception(seeds, layouts, robot: str = "Panda", tasks=("T1", "T2", "T3", "T4", "T5"),
                        checkpoint=None, workers: int = 1, progress: bool = True,
                        frames_checkpoint: str | None = "") -> dict:
    """Per layout and over all: the figures of the module docstring. ``frames_checkpoint``: the
    frames scorer whose VOC is measured ("": the shipped one; None: no VOC)."""
    from tqdm import tqdm

    jobs = [(checkpoint, t, int(s), lay, robot, frames_checkpoint)
            for lay in layouts for s in seeds for t in tasks]
    if workers <= 1:
        episodes = [_work(j) for j in tqdm(jobs, desc="episodes", disable=not progress)]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            episodes = list(tqdm(pool.imap(_work, jobs), total=len(jobs), desc="episodes",
                                 disable=not progress))
    out = {"all": summarise(episodes)}
    for lay in layouts:
        out[lay] = summarise([e for e in episodes if e["layout"] == lay])
    return out


__all__ = ["evaluate_perception", "run_episode", "summarise"]
