"""Collecting world-model transitions: the exploration policy, jobs, parallel resumable collection.

**Policy** (:class:`ExplorationPolicy`). Every episode is one training task of the task family
(:func:`uamcts.domain.tasks.task_family`, never T1-T5) in one layout from one seed. At each step,
outside an expert segment, the policy starts one with probability ``p_expert``: the optimal
symbolic plan (A*) from the current facts to the task's goal, of which it follows a random prefix
(2 to 12 actions, or the whole plan one time in three); a failed action ends the segment.
Otherwise it takes a random action of the type-legal action list: uniformly among all of them
with probability ``1 - p_applicable``, or uniformly among those the symbolic rules deem applicable
(useful ones: navigating to where the robot stands is left out). Uniform actions teach the model
what is infeasible where; applicable ones and expert segments reach the deep states of the tasks.

**Jobs and shards.** A collection is a fixed list of jobs; job ``i`` of subset ``s`` draws its
episodes from ``numpy.random.SeedSequence([seed, code(s), i])`` and writes exactly one shard of
``shard_size`` transitions (the last episode is cut). Initial-condition seeds of the training
subset are drawn below 2**30, those of every evaluation subset at or above it, so evaluation
episodes never share a seed with training ones.

**Resuming.** Rerunning the same command skips every job whose shard is in the manifest (or on
disk, complete, and from this very job: a kill between writing a shard and updating the manifest
loses nothing); a kill loses only the shards in flight. Asking for more transitions adds jobs.
Rerunning with a different source, seed, shard size, split or policy into the same directory is
refused.

**Action probes** (``PolicyConfig.probes``, ``uamcts collect --probes K``). The planner asks the
model about every action at every state it visits, most of them infeasible there; the policy's
own actions cover those pairs thinly. With ``probes = K`` each visited state also records the
outcome of K extra actions drawn uniformly among all of them (without replacement), applied to
the same state without moving on (rows with ``probe`` True, sharing the state's episode and
step). A shard still holds exactly ``shard_size`` rows, probes included. Symbolic source only: the
symbolic source answers a probe for free (:meth:`~.sources.SymbolicSource.probe`); in physics
every probe is a whole primitive executed and rolled back, which multiplies the collection time
by 1 + K and needs a snapshot of the skill executor as well as of the kitchen, so ``collect``
refuses probes with the physics source.

**Splits.** ``train``: subset ``train`` (the training layouts, the policy). ``eval``: subsets
``unseen_seeds`` (training layouts, the policy, new seeds), ``unseen_layout`` (the held-out
layout, the policy) and ``t1_t5_expert`` (T1-T5 on every layout, their optimal plans from the
start to the goal), a third of the transitions each.
"""

from __future__ import annotations

import math
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from uamcts.errors import ConfigError, DatasetError
from uamcts.domain import rules as D
from uamcts.domain.vocabulary import NUM_ACTIONS, vocabulary_hash

from .dataset import (
    KIND,
    MANIFEST,
    SCHEMA_VERSION,
    TransitionBuffer,
    read_manifest,
    read_shard_header,
    write_manifest,
    write_shard,
)

TRAIN_LAYOUTS = ("galley", "l_shape")
HELDOUT_LAYOUT = "island"
SUBSETS = ("train", "unseen_seeds", "unseen_layout", "t1_t5_expert")
EVAL_SUBSETS = SUBSETS[1:]
_SUBSET_CODE = {s: i for i, s in enumerate(SUBSETS)}
TRAIN_SEED_LIMIT = 2**30


@dataclass(frozen=True)
class PolicyConfig:
    p_expert: float = 0.15  # per step, outside a segment: start an expert segment
    p_applicable: float = 0.5  # of the random actions: drawn among the applicable ones
    segment: tuple[int, int] = (2, 12)  # length range of an expert segment (inclusive)
    p_full_plan: float = 0.33  # follow the whole plan instead
    episode_length: tuple[int, int] = (30, 60)  # steps per episode (inclusive)
    max_nodes: int = 20_000  # A* node cap per expert segment (a capped search means random)
    probes: int = 0  # extra actions tried at every visited state without moving on (symbolic only)

    def __post_init__(self) -> None:
        for name in ("p_expert", "p_applicable", "p_full_plan"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"policy {name} must be in [0, 1], got {v}")
        if not 1 <= self.segment[0] <= self.segment[1]:
            raise ConfigError(f"policy segment range {self.segment} is not 1 <= lo <= hi")
        if not 0 <= self.probes <= NUM_ACTIONS:
            raise ConfigError(f"policy probes must be in [0, {NUM_ACTIONS}], got {self.probes}")
        if not 1 <= self.episode_length[0] <= self.episode_length[1]:
            raise ConfigError(f"policy episode_length range {self.episode_length} is not 1 <= lo <= hi")


class ExplorationPolicy:
    """Type-legal random actions mixed with expert segments of the episode's task."""

    def __init__(self, task, rng: np.random.Generator, config: PolicyConfig = PolicyConfig()):
        self.task, self.rng, self.cfg = task, rng, config
        self.segment: list[int] = []
        self.expert_steps = 0

    def _plan(self, facts) -> list[int]:
        from uamcts.domain.astar import PlanningError, search

        try:
            plan = [a.index for a in search(facts, self.task.goal, max_nodes=self.cfg.max_nodes).plan]
        except PlanningError:
            return []
        if not plan:
            return []
        if self.rng.random() >= self.cfg.p_full_plan:
            lo, hi = self.cfg.segment
            plan = plan[: int(self.rng.integers(lo, hi + 1))]
        return plan

    def act(self, facts: np.ndarray) -> int:
        if not self.segment and self.rng.random() < self.cfg.p_expert:
            self.segment = self._plan(facts)
        if self.segment:
            self.expert_steps += 1
            return self.segment.pop(0)
        if self.rng.random() < self.cfg.p_applicable:
            ok = np.flatnonzero(D.applicable(facts, useful=True))
            if len(ok):
                return int(ok[self.rng.integers(len(ok))])
        return int(self.rng.integers(NUM_ACTIONS))

    def feedback(self, success: bool) -> None:
        if not success:
            self.segment = []


# --------------------------------------------------------------------------------------------
# Jobs
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    subset: str
    index: int
    transitions: int
    seed: int
    source: str
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    layouts: tuple[str, ...] = TRAIN_LAYOUTS
    heldout_layout: str = HELDOUT_LAYOUT

    @property
    def key(self) -> str:
        return f"{self.subset}:{self.index}"

    @property
    def file(self) -> str:
        return f"shard-{self.subset}-{self.index:05d}.safetensors"

    def episode_id(self, k: int) -> int:
        return (_SUBSET_CODE[self.subset] * 100_000 + self.index) * 10_000 + k


def _episode_spec(job: Job, rng: np.random.Generator):
    from uamcts.domain.tasks import TASKS, task_family

    lo = 0 if job.subset == "train" else TRAIN_SEED_LIMIT
    env_seed = int(rng.integers(lo, lo + TRAIN_SEED_LIMIT))
    if job.subset == "t1_t5_expert":
        task = TASKS[int(rng.integers(len(TASKS)))]
        layouts = tuple(job.layouts) + (job.heldout_layout,)
    else:
        task = task_family(rng, 1)[0]
        layouts = (job.heldout_layout,) if job.subset == "unseen_layout" else tuple(job.layouts)
    layout = layouts[int(rng.integers(len(layouts)))]
    return task, layout, env_seed


def run_episode(source, task, layout: str, env_seed: int, rng, policy: PolicyConfig, buf: TransitionBuffer,
                episode: int, budget: int, expert_only: bool = False, subset: str = "train") -> dict:
    """One episode into ``buf`` (at most ``budget`` transitions); returns its metadata."""
    from uamcts.domain.astar import search

    state = source.reset(task, layout, env_seed)
    if expert_only:
        plan = [a.index for a in search(state.facts, task.goal).plan]
        length = len(plan)
        pol = None
    else:
        lo, hi = policy.episode_length
        length = int(rng.integers(lo, hi + 1))
        pol = ExplorationPolicy(task, rng, policy)
    n = min(length, budget)
    probes = 0 if pol is None else policy.probes
    start = len(buf)
    steps = 0
    for k in range(n):
        if len(buf) - start >= budget:
            break
        a = plan[k] if pol is None else pol.act(state.facts)
        if probes:
            extra = rng.choice(NUM_ACTIONS, size=probes, replace=False)
        nxt, outcome, done = source.step(a)
        buf.add(state, a, nxt, outcome, episode, k)
        steps += 1
        for b in (extra if probes else ()):
            if len(buf) - start >= budget:
                break
            # the probe is answered from the state before the step, which the source no longer holds
            pn, po = source.probe(int(b), state)
            buf.add(state, int(b), pn, po, episode, k, probe=True)
        if pol is not None:
            pol.feedback(outcome.success)
        state = nxt
        if done or (pol is None and not outcome.success):
            break
    meta = {"id": episode, "subset": subset, "task": task.id, "triple": list(task.triple), "layout": layout,
            "seed": env_seed, "steps": steps, "goal_reached": bool(task.is_success(state)),
            "expert_steps": steps if pol is None else pol.expert_steps}
    buf.episodes.append(meta)
    return meta


def generate(job: Job):
    """Run one job in memory; returns its :class:`~.dataset.Transitions`."""
    from .sources import make_source

    source = make_source(job.source)
    rng = np.random.default_rng(np.random.SeedSequence([job.seed, _SUBSET_CODE[job.subset], job.index]))
    buf = TransitionBuffer()
    k = 0
    try:
        while len(buf) < job.transitions:
            task, layout, env_seed = _episode_spec(job, rng)
            run_episode(source, task, layout, env_seed, rng, job.policy, buf, job.episode_id(k),
                        job.transitions - len(buf), expert_only=job.subset == "t1_t5_expert",
                        subset=job.subset)
            k += 1
    finally:
        close = getattr(source, "close", None)
        if close:
            close()
    return buf.freeze()


def run_job(job: Job, out: str) -> dict:
    """Run one job and write its shard; returns the shard's manifest entry."""
    t0 = time.perf_counter()
    data = generate(job)
    wall = time.perf_counter() - t0
    entry = write_shard(Path(out) / job.file, data,
                        {"key": job.key, "subset": job.subset, "source": job.source, "seed": job.seed})
    entry["subset"] = job.subset
    entry["wall_s"] = round(wall, 2)
    return entry


def plan_jobs(transitions: int, *, split: str, source: str, seed: int, shard_size: int,
              policy: PolicyConfig, layouts=TRAIN_LAYOUTS, heldout_layout=HELDOUT_LAYOUT) -> list[Job]:
    if transitions < 1:
        raise ConfigError(f"--transitions must be >= 1, got {transitions}")
    if shard_size < 1:
        raise ConfigError(f"shard size must be >= 1, got {shard_size}")
    if split == "train":
        per = {"train": transitions}
    elif split == "eval":
        third = math.ceil(transitions / 3)
        per = {s: third for s in EVAL_SUBSETS}
    else:
        from uamcts.errors import UnknownNameError

        raise UnknownNameError("split", split, ("train", "eval"))
    jobs = []
    for subset, total in per.items():
        n_jobs = math.ceil(total / shard_size)
        for i in range(n_jobs):
            size = min(shard_size, total - i * shard_size)
            jobs.append(Job(subset, i, size, seed, source, policy, tuple(layouts), heldout_layout))
    return jobs


def _config(split, source, seed, shard_size, policy, layouts, heldout_layout) -> dict:
    import json

    cfg = {"split": split, "source": source, "seed": seed, "shard_size": shard_size,
           "policy": asdict(policy), "layouts": list(layouts), "heldout_layout": heldout_layout}
    return json.loads(json.dumps(cfg))  # as it reads back from the manifest


def _totals(shards: list[dict]) -> dict:
    tot = {"transitions": 0, "episodes": 0, "successes": 0, "failures": 0, "probes": 0, "violations": {},
           "subsets": {}}
    for s in shards:
        tot["transitions"] += s["transitions"]
        tot["episodes"] += s["episodes"]
        tot["successes"] += s["successes"]
        tot["failures"] += s["transitions"] - s["successes"]
        tot["probes"] += s.get("probes", 0)
        for k, v in s["violations"].items():
            tot["violations"][k] = tot["violations"].get(k, 0) + v
        sub = tot["subsets"].setdefault(s.get("subset", "train"), {"transitions": 0, "episodes": 0})
        sub["transitions"] += s["transitions"]
        sub["episodes"] += s["episodes"]
    return tot


def collect(out, transitions: int, *, workers: int = 1, source: str = "symbolic", seed: int = 0,
            shard_size: int = 5000, split: str = "train", policy: PolicyConfig = PolicyConfig(),
            layouts=TRAIN_LAYOUTS, heldout_layout: str = HELDOUT_LAYOUT, progress: bool = True,
            command: str | None = None) -> dict:
    """Collect (or resume collecting) ``transitions`` into directory ``out``; returns the manifest."""
    from .sources import SOURCES

    if source not in SOURCES:
        from uamcts.errors import UnknownNameError

        raise UnknownNameError("transition source", source, SOURCES)
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if source == "physics":
        from .sources import PhysicsSource

        if policy.probes:
            raise ConfigError("action probes (--probes) need the symbolic source: in physics every probe "
                              "would be a whole primitive executed and rolled back (see docs/world_model.md)")
        PhysicsSource()  # fail fast, with the clear message, before any worker starts
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = _config(split, source, seed, shard_size, policy, layouts, heldout_layout)
    jobs = plan_jobs(transitions, split=split, source=source, seed=seed, shard_size=shard_size,
                     policy=policy, layouts=layouts, heldout_layout=heldout_layout)
    command = command or " ".join(shlex.quote(a) for a in ["uamcts", *sys.argv[1:]])

    if (out / MANIFEST).exists():
        manifest = read_manifest(out)
        if manifest.get("schema_version") != SCHEMA_VERSION:
            raise DatasetError(
                f"{out} holds a schema-{manifest.get('schema_version')} dataset (readable, but this "
                f"uamcts writes schema {SCHEMA_VERSION}); collect into a new --out directory")
        if manifest.get("config") != config:
            raise DatasetError(
                f"{out} holds a dataset collected with another configuration "
                f"({manifest.get('config')}); use a new --out directory")
    else:
        manifest = {"kind": KIND, "schema_version": SCHEMA_VERSION, "vocabulary_hash": vocabulary_hash(),
                    "source": source, "config": config, "commands": [], "shards": [], "complete": False}
    manifest["commands"] = manifest.get("commands", []) + [command]
    sizes = {j.key: j.transitions for j in jobs}
    # a shard recorded with another size (the last, partial shard of a smaller collection) is redone
    done = {s["key"]: s for s in manifest["shards"] if sizes.get(s["key"], s["transitions"]) == s["transitions"]}
    # adopt shards written before a kill but not yet recorded
    for job in jobs:
        p = out / job.file
        if job.key not in done and p.is_file():
            try:
                h = read_shard_header(p)
            except DatasetError:
                p.unlink()
                continue
            if h.get("key") == job.key and h.get("transitions") == job.transitions and h.get("seed") == seed \
                    and h.get("source") == source and h.get("vocabulary_hash") == vocabulary_hash():
                from .dataset import _sha256, read_shard

                data = read_shard(p)
                c = data.counts()
                done[job.key] = {"file": p.name, "key": job.key, "subset": job.subset,
                                 "transitions": len(data), "episodes": c["episodes"],
                                 "successes": c["successes"], "probes": c["probes"],
                                 "violations": c["violations"],
                                 "sha256": _sha256(p)}
    for stale in out.glob("*.tmp*"):
        stale.unlink(missing_ok=True)
    todo = [j for j in jobs if j.key not in done]

    def save(complete: bool) -> None:
        order = {j.key: i for i, j in enumerate(jobs)}
        shards = sorted(done.values(), key=lambda s: order.get(s["key"], len(order)))
        manifest["shards"] = shards
        manifest["counts"] = _totals(shards)
        manifest["target_transitions"] = max(transitions, manifest.get("target_transitions", 0))
        manifest["complete"] = complete
        manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S")
        write_manifest(out, manifest)

    save(not todo)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=sum(j.transitions for j in jobs), initial=sum(s["transitions"] for s in done.values()),
                   unit="tr", desc=f"collect ({source})", dynamic_ncols=True)
    try:
        if workers == 1 or len(todo) <= 1:
            for job in todo:
                entry = run_job(job, str(out))
                done[job.key] = entry
                save(len(done) >= len(jobs))
                if bar:
                    bar.update(entry["transitions"])
        else:
            import multiprocessing as mp
            from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

            ctx = mp.get_context("spawn")
            # one BLAS thread per worker: the workers are the parallelism (uamcts.threads)
            from uamcts.threads import limit_for_this_process

            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=limit_for_this_process) as pool:
                futures = {pool.submit(run_job, job, str(out)): job for job in todo}
                try:
                    pending = set(futures)
                    while pending:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for fut in finished:
                            entry = fut.result()
                            done[futures[fut].key] = entry
                            save(len(done) >= len(jobs))
                            if bar:
                                bar.update(entry["transitions"])
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
    finally:
        if bar:
            bar.close()
    save(len(done) >= len(jobs))
    return manifest


__all__ = [
    "EVAL_SUBSETS",
    "ExplorationPolicy",
    "HELDOUT_LAYOUT",
    "Job",
    "PolicyConfig",
    "SUBSETS",
    "TRAIN_LAYOUTS",
    "collect",
    "generate",
    "plan_jobs",
    "run_episode",
    "run_job",
]
