"""Training data of the learned scorer and prior: symbolic expert plans of the TRAINING task family.

Never T1-T5: the tasks come from :func:`uamcts.domain.tasks.training_tasks` (whose triples are
disjoint from T1-T5's by construction; :func:`build_dataset` checks it again).

For every training task and every (layout, seed): the initial state of
``sample_initial(task, layout, default_rng(seed))``, the A* plan to the goal and the states along
it (``expert`` states: progress label ``task.checklist_progress``, next-action label the plan's
action). From expert states, random walks of 1..``walk_len`` applicable actions give
``perturbed`` states (progress label; a share of them is replanned with A* for a next-action
label, so the prior also learns to recover). The learners see the facts and the instruction
text only; the goal is used here to make LABELS.

**The progress label** (:func:`progress_label`, ``label="blend"``, the default) mixes two
readings of "how far along is the task": the ordered checklist (``task.checklist_progress``:
jumps of 1/n when a sub-goal is reached, flat in between) and the remaining length of an optimal
plan (``1 - d(s) / PLAN_HORIZON``, clipped at 0: it moves with every useful action and falls
when an action undoes work). A potential that is flat for the five actions between "the mug is
out of the cabinet" and "the mug is clean" gives the search no gradient there; the plan part
does, the way progress estimators trained on the time index of demonstrations do.
``label="checklist"`` keeps the checklist alone.

**DAgger** (:func:`add_policy_states`): random walks rarely reach the states a learned prior's
own mistakes lead to (say the agent fetched the pan before it cleared the full sink basin, and
now stands at the sink holding a dirty pan). So the trained prior is rolled out on the training
tasks (sampling its distribution over the applicable actions, with the expert's action mixed in
with probability ``expert_mix``), every state it visits is labelled with the A* expert's next
action and the checklist progress, and the aggregate is trained on again (Ross et al., 2011).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from uamcts.errors import ConfigError

#: remaining optimal actions at which the plan part of the progress label reaches 0 (the five
#: tasks need 15 to 19 from their start; the family 2 to 20)
PLAN_HORIZON = 20
#: weight of the plan part of the blended label (1 - weight: the checklist)
PLAN_WEIGHT = 0.5
LABELS = ("blend", "checklist")


def progress_label(task, facts: np.ndarray, remaining: int | None, label: str = "blend") -> float:
    """The scorer's training target for ``facts`` under ``task`` (see the module doc).

    ``remaining`` is the length of an optimal plan from ``facts`` (None: no plan remains, the
    plan part is 0).
    """
    checklist = float(task.checklist_progress(facts))
    if label == "checklist":
        return checklist
    plan = 0.0 if remaining is None else max(0.0, 1.0 - remaining / PLAN_HORIZON)
    return (1.0 - PLAN_WEIGHT) * checklist + PLAN_WEIGHT * plan


def _optimal_plan(facts: np.ndarray, task) -> tuple | None:
    """An A* plan from ``facts`` to the task's goal; None when there is none (or the search limit)."""
    from uamcts.domain.astar import search

    try:
        return search(facts, task.goal).plan
    except Exception:  # noqa: BLE001 - no plan, or the search limit
        return None


def _progress_bar(total: int, desc: str, progress: bool):
    if not progress:
        return None
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="task", file=sys.stderr)


def _check_label(label: str) -> None:
    if label not in LABELS:
        from uamcts.errors import UnknownNameError

        raise UnknownNameError("progress label", label, LABELS)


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
    label: str = "blend",
) -> Dataset:
    """See the module docstring. Deterministic given the arguments."""
    _check_label(label)
    from uamcts.domain import rules as D
    from uamcts.domain.initial import layout_names, sample_initial
    from uamcts.domain.astar import PlanningError, search
    from uamcts.domain.tasks import EVALUATION_TRIPLES, training_tasks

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
    bar = _progress_bar(len(tasks), "dataset", progress)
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
                P.append(progress_label(task, s, len(plan) - j, label))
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
                    replan = rng.random() < replan_fraction and not task.is_success(w)
                    # one search serves both the plan part of the label and the replanned action
                    rp = _optimal_plan(w, task) if replan or label != "checklist" else None
                    F.append(w)
                    T.append(ti)
                    P.append(progress_label(task, w, None if rp is None else len(rp), label))
                    E.append(False)
                    G.append(g)
                    if replan and rp:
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
              "replan_fraction": replan_fraction, "seed": seed, "label": label, "progress_examples": len(P),
              "action_examples": len(AL), "build_s": round(time.perf_counter() - t0, 2),
              "source": "symbolic expert plans (A*) of uamcts.domain.tasks.training_tasks; never T1-T5"},
    )


def add_policy_states(
    data: Dataset,
    checkpoint,
    *,
    seeds_per_task: int = 2,
    layouts: tuple[str, ...] | None = None,
    expert_mix: float = 0.0,
    temperature: float = 1.0,
    explore: float = 0.0,
    step_factor: float = 2.0,
    seed: int = 1,
    progress: bool = False,
) -> Dataset:
    """One DAgger round: ``data`` plus the states a trained prior visits (see the module doc).

    ``checkpoint`` is a :class:`~uamcts.models.learned.network.LearnedCheckpoint` of kind
    prior. The tasks are ``data``'s training tasks (rebuilt from its meta, never T1-T5); each
    rollout starts from a fresh initial state and lasts at most ``step_factor`` times the
    optimal plan's length plus 5 actions, or until the goal holds or no plan remains. The prior
    is sampled at ``temperature`` and replaced by a uniformly random applicable action with
    probability ``explore``: a prior that already solves the training tasks makes few mistakes
    there, while on unseen tasks it makes others (fetching the pan before clearing the sink
    basin), so the rollouts must wander further than the prior itself would.
    """
    from uamcts.domain import rules as D
    from uamcts.domain.initial import layout_names, sample_initial
    from uamcts.domain.astar import search
    from uamcts.domain.tasks import training_tasks

    if checkpoint.config.kind != "prior":
        raise ConfigError(f"DAgger rolls out a prior, got a {checkpoint.config.kind} checkpoint")
    if not 0.0 <= expert_mix <= 1.0:
        raise ConfigError(f"expert_mix must be in [0, 1], got {expert_mix}")
    t0 = time.perf_counter()
    meta = data.meta
    tasks = training_tasks(int(meta["n_tasks"]), int(meta["task_seed"]))
    if [t.instruction for t in tasks] != list(data.instructions):
        raise ConfigError("the dataset's instructions are not those of its training tasks")
    groups: dict[tuple, int] = {}
    for t in tasks:
        groups.setdefault(t.triple, len(groups))
    layouts = tuple(layouts or meta.get("layouts") or layout_names())
    from uamcts.models.priors.learned import checkpoint_action_probabilities

    rng = np.random.default_rng([seed, 7919])
    F, T, P, G, AF, AT, AL, AG = [], [], [], [], [], [], [], []
    bar = _progress_bar(len(tasks), "dagger", progress)
    n_rollouts = n_deviations = n_goal = 0
    for ti, task in enumerate(tasks):
        g = groups[task.triple]
        for _k in range(seeds_per_task):
            layout = layouts[int(rng.integers(len(layouts)))]
            try:
                facts = sample_initial(task, layout, np.random.default_rng(int(rng.integers(2**31)))).facts()
                plan = list(search(facts, task.goal).plan)
            except Exception:  # noqa: BLE001 - a scenario without a plan is skipped
                continue
            n_rollouts += 1
            for _t in range(int(step_factor * len(plan)) + 5):
                if not plan:  # the goal holds
                    n_goal += 1
                    break
                F.append(facts)
                T.append(ti)
                P.append(progress_label(task, facts, len(plan), meta.get("label", "checklist")))
                G.append(g)
                AF.append(facts)
                AT.append(ti)
                AL.append(plan[0].index)
                AG.append(g)
                ok = D.applicable(facts, useful=True)
                if rng.random() < expert_mix:
                    a = plan[0].index
                elif rng.random() < explore:
                    a = int(rng.choice(np.flatnonzero(ok)))
                else:
                    p = checkpoint_action_probabilities(checkpoint, facts[None], task.instruction)[0]
                    p = p ** (1.0 / temperature) * ok
                    a = int(rng.choice(len(p), p=p / p.sum())) if p.sum() > 0 else plan[0].index
                facts, violation, _ = D.apply(facts, a)
                if a == plan[0].index:
                    plan = plan[1:]  # the rest of an optimal plan stays optimal
                    continue
                n_deviations += 1
                replanned = _optimal_plan(facts, task)
                if replanned is None:  # no plan remains (or the search limit): stop
                    break
                plan = list(replanned)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    cat = lambda a, b, dt: np.concatenate([a, np.array(b, dtype=dt).reshape((-1,) + a.shape[1:])])  # noqa: E731
    new_meta = dict(meta)
    rounds = list(meta.get("dagger", []))
    rounds.append({"rollouts": n_rollouts, "states": len(AL), "deviations": n_deviations,
                   "reached_goal": n_goal, "expert_mix": expert_mix,
                   "temperature": temperature, "explore": explore, "seeds_per_task": seeds_per_task,
                   "seed": seed, "build_s": round(time.perf_counter() - t0, 2)})
    new_meta["dagger"] = rounds
    new_meta["progress_examples"] = len(data.progress) + len(P)
    new_meta["action_examples"] = len(data.a_label) + len(AL)
    return Dataset(
        instructions=list(data.instructions),
        facts=cat(data.facts, F, bool), task_of=cat(data.task_of, T, data.task_of.dtype),
        progress=cat(data.progress, P, np.float32), expert=cat(data.expert, [False] * len(P), bool),
        group=cat(data.group, G, data.group.dtype),
        a_facts=cat(data.a_facts, AF, bool), a_task_of=cat(data.a_task_of, AT, data.a_task_of.dtype),
        a_label=cat(data.a_label, AL, data.a_label.dtype), a_group=cat(data.a_group, AG, data.a_group.dtype),
        meta=new_meta)


__all__ = ["Dataset", "add_policy_states", "build_dataset"]
