"""uamcts: uncertainty-aware Monte Carlo Tree Search grounded in a MuJoCo kitchen.

Sub-packages:
    uamcts.planner  the generic hybrid-UCB MCTS library (Algorithm 1, Eqs. 1-5)
    uamcts.domain   the symbolic domain: vocabulary, State, rules, A*, tasks, goals, suites
    uamcts.sim      the simulated kitchen: MuJoCo scene, facts read from physics, rendering,
                    cameras, and its symbolic twin
    uamcts.skills   discrete primitives executed with mink IK through physics
    uamcts.models   ensemble world model, progress scorers (VLM) and action priors (LLM)
"""

from uamcts.errors import (
    BackendError,
    CheckpointError,
    ConfigError,
    DatasetError,
    SceneError,
    UamctsError,
    UnknownNameError,
)

__version__ = "0.1.0"

__all__ = [
    "BackendError",
    "CheckpointError",
    "ConfigError",
    "DatasetError",
    "SceneError",
    "UamctsError",
    "UnknownNameError",
    "__version__",
]
