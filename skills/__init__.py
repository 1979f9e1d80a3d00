"""The discrete primitives, executed with mink IK through MuJoCo physics.

Public API:
    Executor(kitchen, SkillConfig()).execute(action) -> Outcome
    execute(kitchen, action)                            one-shot, caches an Executor on the kitchen
    SkillConfig, GraspMode                              configuration (friction grasps by default)
    run_expert(task, seed, layout, robot)               the optimal symbolic plan in physics
See docs/skills.md.
"""

from uamcts.skills.config import GraspMode, SkillConfig
from uamcts.skills.executor import Executor, execute, resolve_action
from uamcts.skills.expert import ExpertResult, run_expert

__all__ = ["Executor", "ExpertResult", "GraspMode", "SkillConfig", "execute", "resolve_action", "run_expert"]
