"""uamcts.planner: uncertainty-aware MCTS (Algorithm 1, Eqs. 1-5) over any ``WorldModel``.

Public API::

    from uamcts.planner import Planner, PlannerConfig, preset, PRESETS, search, SearchResult
    from uamcts.planner import WorldModel, TaskModel, ProgressScorer, Prior      # protocols
    from uamcts.planner import UniformPrior, TablePrior, ConstantScorer, NullTask, ProtocolError
    from uamcts.planner import Tree, tree_to_dict, to_json, to_dot, to_html, save_tree

    planner = Planner(preset("full", num_simulations=128))
    result = planner.search(state, world_model, scorer, prior, task=task, rng=rng)
    result.action, result.visits, result.q, result.u, result.simulations_used

See docs/planner.md for the equations, the extensions and their measured effect.
"""

from uamcts.planner.config import PRESETS, PlannerConfig, preset
from uamcts.planner.export import save_tree, to_dot, to_html, to_json, tree_to_dict
from uamcts.planner.protocols import (
    ConstantScorer,
    NullTask,
    Prior,
    ProgressScorer,
    ProtocolError,
    TablePrior,
    TaskModel,
    UniformPrior,
    WorldModel,
    default_state_key,
    normalised_entropy,
)
from uamcts.planner.search import Planner, RootRecord, SearchResult, search
from uamcts.planner.shaping import shaped_return, shaped_reward
from uamcts.planner.tree import Tree
from uamcts.planner.ucb import combined_uncertainty, hybrid_ucb

__all__ = [
    "PRESETS",
    "ConstantScorer",
    "NullTask",
    "Planner",
    "PlannerConfig",
    "Prior",
    "ProgressScorer",
    "ProtocolError",
    "RootRecord",
    "SearchResult",
    "TablePrior",
    "TaskModel",
    "Tree",
    "UniformPrior",
    "WorldModel",
    "combined_uncertainty",
    "default_state_key",
    "hybrid_ucb",
    "normalised_entropy",
    "preset",
    "save_tree",
    "search",
    "shaped_return",
    "shaped_reward",
    "to_dot",
    "to_html",
    "to_json",
    "tree_to_dict",
]
