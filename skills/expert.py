"""The scripted expert: the symbolic optimal plan, executed primitive by primitive in physics.

After each step the facts read from physics are compared with the symbolic prediction for that
step (the rules applied to the facts before it); the disagreements are counted by fact.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from uamcts.domain.vocabulary import FACTS
from uamcts.skills.config import SkillConfig

#: simulated seconds between two frames given to ``frame_callback`` (the video's frame spacing)
FRAME_SECONDS = 0.1


@dataclass
class ExpertResult:
    task: str
    seed: int
    layout: str
    robot: str
    success: bool
    steps: int
    plan_length: int
    violations: int
    violation_kinds: dict[str, int]
    facts_match_steps: int  # steps whose physics facts equal the symbolic prediction
    fact_mismatches: dict[str, int]
    sim_time_s: float
    wall_time_s: float
    physics_steps: int
    trace: list[dict] = field(default_factory=list)
    stopped_at: str | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def run_expert(task="T1", seed: int = 0, layout: str = "galley", robot: str = "Panda",
               skill_config: SkillConfig | None = None, stop_on_failure: bool = True,
               frame_callback=None, timestep: float | None = None) -> ExpertResult:
    """Execute ``task``'s optimal plan from the initial state of ``seed``.

    ``stop_on_failure``: a failed primitive ends the episode (the plan no longer applies); else
    the expert goes on with the rest of the plan. ``frame_callback(kitchen)`` is called every
    tenth of a simulated second (video recording). ``timestep``: the physics step in seconds
    (None: the kitchen's default, 4 ms).
    """
    from uamcts.skills.env import KitchenEnv
    from uamcts.domain.astar import search

    t0 = time.perf_counter()
    env = KitchenEnv(task, layout=layout, robot=robot, skill_config=skill_config, timestep=timestep)
    _, info = env.reset(seed=seed)
    plan = search(info["initial"].facts(), env.task.goal).plan
    if frame_callback is not None:
        every = max(1, round(FRAME_SECONDS / env.kitchen.model.opt.timestep))
        env.set_frame_callback(frame_callback, every=every)
    kinds: Counter = Counter()
    mism: Counter = Counter()
    match = 0
    trace = []
    physics = 0
    success = False
    stopped = None
    for a in plan:
        _, _, done, _, step_info = env.step(a.index)
        o = step_info["outcome"]
        physics += o.physics_steps
        predicted = step_info["predicted_facts"]
        facts = step_info["state"].facts
        diff = [FACTS[i].key for i in np.flatnonzero(facts != predicted)]
        if diff:
            mism.update(diff)
        else:
            match += 1
        if o.violation:
            kinds[o.violation.value] += 1
        trace.append({"action": a.name, **o.to_dict(), "fact_mismatches": diff})
        success = step_info["success"]
        if not o.success and stop_on_failure:
            stopped = a.name
            break
    env.close()
    return ExpertResult(
        env.task.id, seed, layout, robot, bool(success), len(trace), len(plan), sum(kinds.values()),
        dict(kinds), match, dict(mism), physics * env.kitchen.model.opt.timestep,
        time.perf_counter() - t0, physics, trace, stopped,
    )


