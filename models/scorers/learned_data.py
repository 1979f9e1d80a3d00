"""Training data of the learned scorer and prior: symbolic expert plans of the TRAINING task family.

Never T1-T5: the tasks come from :func:`uamcts.scenes.tasks.training_tasks` (whose triples are
disjoint from T1-T5's by construction; :func:`build_dataset` checks it again).

For every training task and every (layout, seed): the initial state of
``sample_initial(task, layout, default_rng(seed))``, the A* plan to the goal and the states along
it (``expert`` states: progress label ``task.checklist_progress``, next-action label the plan's
action). From expert states, random walks of 1..``walk_len`` applicable actions give
``perturbed`` states (progress label; a share of them is replanned with A* for a next-action
label, so the prior also learns to recover). The learners see the facts and the instruction
text only; the goal is used here to make LABELS.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from uamcts.errors import ConfigError


@dataclass
class Dataset:
    instructions: list[str]
    # progress examples
    facts: np.ndarray  # bool[N, F]
    task_of: np.ndarray  # int[N] index into instructions
    progress: np.ndarray  # float32[N]
    expert: np.ndarray  # bool[N]: on an expert plan
    group: np.ndarray  # int[N]: the triple index (for a split by triple)
    # next-action examples
    a_facts: np.ndarray  # bool[M, F]
    a_task_of: np.ndarray
    a_label: np.ndarray  # int[M]
    a_group: np.ndarray
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.progress)


def build_dataset(
    n_tasks: int = 192,
    *,
    task_seed: int = 0,
    seeds_per_task: int = 2,
    layouts: tuple[str, ...] | None = None,
    walks_per_state: int = 2,
    walk_len: int = 4,
    replan_fraction: float = 0.25,
    seed: int = 0,
    progress: bool = False,
) -> Dataset:
    """See the module docstring. Deterministic given the arguments."""
    from uamcts.scenes import domain as D
    from uamcts.scenes.initial import layout_names, sample_initial
    from uamcts.scenes.search import PlanningError, search
    from uamcts.scenes.tasks import EVALUATION_TRIPLES, training_tasks

    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    tasks = training_tasks(n_tasks, task_seed)
    if any(t.triple in EVALUATION_TRIPLES for t in tasks):  # pragma: no cover - guaranteed by task_family
        raise ConfigError("a training task has the triple of an evaluation task")
    layouts = tuple(layouts or layout_names())
    instructions: list[str] = []
    triples: dict[tuple, int] = {}
    F, T, P, E, G = [], [], [], [], []
    AF, AT, AL, AG = [], [], [], []
    bar = None
    if progress:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc="dataset", unit="task", file=sys.stderr)
    n_plans = n_failed = 0
    for task in tasks:
        ti = len(instructions)
        instructions.append(task.instruction)
        g = triples.setdefault(task.triple, len(triples))
        for k in range(seeds_per_task):
            layout = layouts[int(rng.integers(len(layouts)))]
            try:
                init = sample_initial(task, layout, np.random.default_rng(int(rng.integers(2**31))))
                facts = init.facts()
                plan = search(facts, task.goal).plan
            except (PlanningError, Exception):  # noqa: BLE001 - a scenario without a plan is skipped
                n_failed += 1
                continue
            n_plans += 1
            states = [facts]
            for a in plan:
                facts, violation, _ = D.apply(facts, a)
                if violation is not None:  # pragma: no cover
                    break
                states.append(facts)
            for j, s in enumerate(states):
                F.append(s)
                T.append(ti)
                P.append(task.checklist_progress(s))
                E.append(True)
                G.append(g)
                if j < len(plan):
                    AF.append(s)
                    AT.append(ti)
                    AL.append(plan[j].index)
                    AG.append(g)
                for _w in range(walks_per_state):
                    w = s
                    for _step in range(int(rng.integers(1, walk_len + 1))):
                        ok = np.flatnonzero(D.applicable(w, useful=True))
                        if not len(ok):
                            break
                        w, violation, _ = D.apply(w, int(ok[rng.integers(len(ok))]))
                    F.append(w)
                    T.append(ti)
                    P.append(task.checklist_progress(w))
                    E.append(False)
                    G.append(g)
                    if rng.random() < replan_fraction and not task.is_success(w):
                        try:
                            rp = search(w, task.goal).plan
                        except Exception:  # noqa: BLE001
                            continue
                        if rp:
                            AF.append(w)
                            AT.append(ti)
                            AL.append(rp[0].index)
                            AG.append(g)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    if not F:
        raise ConfigError("no training data: every scenario failed to plan")
    return Dataset(
        instructions=instructions,
        facts=np.array(F, dtype=bool), task_of=np.array(T), progress=np.array(P, dtype=np.float32),
        expert=np.array(E, dtype=bool), group=np.array(G),
        a_facts=np.array(AF, dtype=bool), a_task_of=np.array(AT), a_label=np.array(AL), a_group=np.array(AG),
        meta={"tasks": len(tasks), "triples": len(triples), "plans": n_plans, "failed": n_failed,
              "layouts": list(layouts), "n_tasks": n_tasks, "task_seed": task_seed,
              "seeds_per_task": seeds_per_task, "walks_per_state": walks_per_state, "walk_len": walk_len,
              "replan_fraction": replan_fraction, "seed": seed, "progress_examples": len(P),
              "action_examples": len(AL), "build_s": round(time.perf_counter() - t0, 2),
              "source": "symbolic expert plans (A*) of uamcts.scenes.tasks.training_tasks; never T1-T5"},
    )


__all__ = ["Dataset", "build_dataset"]
