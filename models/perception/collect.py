"""Frames and their labels from physics episodes: the perception model's training data.

Each episode resets a task's initial conditions in the physics kitchen and acts: mostly the
symbolic optimal plan from the facts now true (replanned after every primitive), sometimes
(``epsilon``) an applicable action drawn at random, so that the frames also show failed grasps,
doors left open and objects where no plan puts them. Before the first action the head camera
surveys the kitchen from every station, as the agent's survey does (:mod:`.estimator`).

Per state it keeps ``renders`` randomised renderings (:meth:`Randomisation.training`) of the
head and wrist cameras (RGB, depth quantised to 8 bits), the pixels of every entity in view
(from segmentation: labels only), the true facts and features, and the proprioception the
robot has. Labels come from the simulator: privileged at training time only.

One ``.npz`` shard per episode (no pickle), written atomically; a shard already there is
skipped, so an interrupted collection resumes. ``python -m uamcts.models.perception.collect
--help`` for the options.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uamcts.errors import ConfigError

#: the proprioception the perception model reads (odometry and the gripper): feature names
PROPRIO_FEATURES = ("base.x", "base.y", "base.sin_yaw", "base.cos_yaw", "gripper.opening")
DEPTH_SCALE = 255.0 / 4.0  # uint8 per metre: 1.6 cm steps to 4 m
#: nodes of one replanning search (the optimal plans of T1-T5 need a few thousand)
REPLAN_NODES = 50_000


@dataclass(frozen=True)
class Job:
    layout: str
    task: str
    seed: int
    robot: str = "Panda"
    size: int = 96
    renders: int = 2
    epsilon: float = 0.2

    @property
    def name(self) -> str:
        return f"{self.layout}_{self.robot}_{self.task}_{self.seed}"


def quantise_depth(d: np.ndarray) -> np.ndarray:
    """Metric depth -> the uint8 the networks read (DEPTH_SCALE per metre)."""
    return np.clip(np.rint(d * DEPTH_SCALE), 0, 255).astype(np.uint8)


def view_arrays(captures, size: int) -> dict[str, np.ndarray]:
    """The networks' image inputs for captures (:class:`uamcts.sim.cameras.Frames`): head and
    wrist RGB and quantised depth, stacked; a capture without a wrist view (the survey) gets a
    blank one, as in training."""
    blank = np.zeros((size, size), dtype=np.uint8)
    return {
        "head_rgb": np.stack([f.rgb["head"] for f in captures]),
        "head_depth": np.stack([quantise_depth(f.depth["head"]) for f in captures]),
        "wrist_rgb": np.stack([f.rgb["wrist"] if "wrist" in f.rgb else np.stack([blank] * 3, -1)
                               for f in captures]),
        "wrist_depth": np.stack([quantise_depth(f.depth["wrist"]) if "wrist" in f.depth else blank
                                 for f in captures]),
    }


def proprio_vector(state, survey_pose=None) -> np.ndarray:
    """float32[6]: odometry, gripper, and 1.0 for a survey frame (the head placed at a station,
    the wrist view blank). ``survey_pose``: that station's base pose."""
    from uamcts.domain.state import FEATURE_INDEX

    v = np.array([state.features[FEATURE_INDEX[n]] for n in PROPRIO_FEATURES] + [0.0],
                 dtype=np.float32)
    if survey_pose is not None:
        import math

        v[:4] = (survey_pose.x, survey_pose.y, math.sin(survey_pose.yaw), math.cos(survey_pose.yaw))
        v[5] = 1.0
    return v


#: the training family's tasks named "family:K" (never T1-T5's triples): more kinds of state
FAMILY_SIZE = 64


def resolve_task(name: str):
    """A task id, or ``family:K``: the K-th of the training family's tasks."""
    from uamcts.domain.tasks import get_task, training_tasks

    if name.startswith("family:"):
        k = int(name.split(":", 1)[1])
        if not 0 <= k < FAMILY_SIZE:
            raise ConfigError(f"family task index must be in 0..{FAMILY_SIZE - 1}, got {k}")
        return training_tasks(FAMILY_SIZE, seed=0)[k]
    return get_task(name)


def run_job(job: Job, out_dir: Path) -> Path | None:
    """Collect one episode into ``out_dir/<job.name>.npz``; None when the shard is already there."""
    from uamcts.models.perception.labels import ENTITIES, entity_of_geom, pixel_counts
    from uamcts.domain import rules as domain
    from uamcts.domain.astar import PlanningError, search
    from uamcts.sim.cameras import Randomisation, RobotCameras
    from uamcts.domain.vocabulary import STATIONS
    from uamcts.sim.kitchen import KitchenConfig
    from uamcts.skills.physics_world import PhysicsWorld

    target = out_dir / f"{job.name}.npz"
    if target.exists():
        return None
    rng = np.random.default_rng([job.seed, 7919, sum(map(ord, job.task + job.layout))])
    world = PhysicsWorld(KitchenConfig(layout=job.layout, robot=job.robot))
    state = world.reset(resolve_task(job.task), job.seed)
    kitchen = world.kitchen
    geom_entity = entity_of_geom(kitchen.km)
    cams = RobotCameras(kitchen, job.size)
    rand = Randomisation.training()
    n_entities = len(ENTITIES)
    rows: dict[str, list] = {k: [] for k in ("head_rgb", "head_depth", "wrist_rgb", "wrist_depth",
                                             "counts", "facts", "features", "proprio", "step")}

    def record(step: int, survey_pose=None) -> None:
        views = ("head",) if survey_pose is not None else ("head", "wrist")
        for _ in range(job.renders):
            f = cams.capture(views, rng=rng, randomisation=rand, segmentation=True,
                             head_pose=survey_pose)
            counts = np.zeros((2, n_entities), dtype=np.int32)
            for vi, v in enumerate(("head", "wrist")):
                if v in f.rgb:
                    counts[vi] = pixel_counts(f.segmentation[v], geom_entity)
            for k, a in view_arrays([f], job.size).items():
                rows[k].append(a[0])
            rows["counts"].append(counts)
            rows["facts"].append(state.facts.copy())
            rows["features"].append(state.features.copy())
            rows["proprio"].append(proprio_vector(state, survey_pose))
            rows["step"].append(step)

    for s in STATIONS:
        record(-1, kitchen.layout.station(s.name))
    goal = world.task.goal
    limit = 2 * len(search(state.facts, goal).plan) + 6
    for step in range(limit):
        record(step)
        if world.task.is_success(state):
            break
        if rng.random() < job.epsilon:
            choices = np.flatnonzero(domain.applicable(state.facts, useful=True))
            if len(choices) == 0:
                break
            a = int(rng.choice(choices))
        else:
            try:
                # bounded: a random action can leave a state whose plan is long to find, and a
                # collection worker must not stall on it
                plan = search(state.facts, goal, max_nodes=REPLAN_NODES).plan
            except PlanningError:
                break
            if not plan:
                break
            a = plan[0].index
        state, outcome = world.step(a)
        if outcome.violation is not None and outcome.violation.value == "sim_unstable":
            break
    cams.close()
    world.close()
    arrays = {k: np.stack(v) for k, v in rows.items()}
    tmp = target.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, target)
    return target


def _run(args: tuple[Job, str]) -> tuple[str, float, int]:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from uamcts.threads import limit_for_this_process

    limit_for_this_process(1)
    job, out = args
    t0 = time.perf_counter()
    p = run_job(job, Path(out))
    n = 0 if p is None else int(np.load(p)["facts"].shape[0])
    return job.name, time.perf_counter() - t0, n


def parse_range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def main(argv: list[str] | None = None) -> int:
    from uamcts.domain.layout_names import LAYOUT_NAMES
    from uamcts.domain.tasks import TASK_IDS

    p = argparse.ArgumentParser(prog="python -m uamcts.models.perception.collect",
                                description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="directory of the episode shards")
    p.add_argument("--layouts", default="galley,l_shape")
    p.add_argument("--tasks", default="T1,T2,T3,T4,T5",
                   help="task ids, or family:A-B for the training family's tasks A..B")
    p.add_argument("--seeds", default="100-119", help="e.g. 100-119 or 1,5,9")
    p.add_argument("--robot", default="Panda")
    p.add_argument("--size", type=int, default=96)
    p.add_argument("--renders", type=int, default=2)
    p.add_argument("--epsilon", type=float, default=0.2)
    p.add_argument("--workers", type=int, default=2)
    a = p.parse_args(argv)
    try:
        layouts = a.layouts.split(",")
        tasks = a.tasks.split(",")
        seeds = parse_range(a.seeds)
    except ValueError as e:
        print(f"error: bad --seeds {a.seeds!r} ({e}); write e.g. 100-119", file=sys.stderr)
        return 2
    for lay in layouts:
        if lay not in LAYOUT_NAMES:
            print(f"error: unknown layout {lay!r}; valid: {', '.join(LAYOUT_NAMES)}", file=sys.stderr)
            return 2
    if a.tasks.startswith("family"):
        tasks = [f"family:{k}" for k in parse_range(a.tasks.split(":", 1)[1])]
    for t in tasks:
        if t not in TASK_IDS and not t.startswith("family:"):
            print(f"error: unknown task {t!r}; valid: {', '.join(TASK_IDS)}", file=sys.stderr)
            return 2
    if not (0.0 <= a.epsilon <= 1.0) or not (1 <= a.renders <= 8) or not (16 <= a.size <= 256):
        print("error: --epsilon must be in 0..1, --renders in 1..8, --size in 16..256", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [Job(lay, t, s, a.robot, a.size, a.renders, a.epsilon)
            for s in seeds for lay in layouts for t in tasks]
    todo = [j for j in jobs if not (out / f"{j.name}.npz").exists()]
    print(f"{len(jobs)} episodes, {len(jobs) - len(todo)} already collected", flush=True)
    from tqdm import tqdm

    if a.workers <= 1:
        results = (_run((j, str(out))) for j in todo)
        for name, dt, n in tqdm(results, total=len(todo), desc="episodes"):
            pass
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(a.workers) as pool:
            for name, dt, n in tqdm(pool.imap_unordered(_run, [(j, str(out)) for j in todo]),
                                    total=len(todo), desc="episodes"):
                pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
