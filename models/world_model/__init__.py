"""The learned ensemble world model (PETS / MBPO style) of the kitchen.

- :mod:`.collect`    the exploration policy and resumable, parallel collection (``uamcts collect``)
- :mod:`.sources`    where transitions come from: ``symbolic`` (now) and ``physics`` (KitchenEnv)
- :mod:`.dataset`    sharded safetensors datasets with a JSON manifest
- :mod:`.structure`  the fact vector as categorical groups plus free bits
- :mod:`.network`    the K-member torch ensemble and its config
- :mod:`.train`      bootstrapped training (``uamcts train-wm``)
- :mod:`.checkpoint` safetensors checkpoints with a JSON header, checked on load
- :mod:`.inference`  the fast numpy path, the torch path and the planner adapter
- :mod:`.heldout`    held-out evaluation (``uamcts eval-wm``)
- :mod:`.benchmark`  ``measure()`` for ``uamcts bench``

Quick use::

    from uamcts.models.world_model import load_world_model
    wm = load_world_model()                 # the shipped default checkpoint
    next_states, p_success, u_wm = wm.step(states, actions)
"""

from __future__ import annotations

from .checkpoint import Checkpoint, default_checkpoint, load_checkpoint, save_checkpoint
from .inference import EnsembleWorldModel, NumpyEnsemble, Prediction, TorchEnsemble, load_world_model
from .network import WMConfig

__all__ = [
    "Checkpoint",
    "EnsembleWorldModel",
    "NumpyEnsemble",
    "Prediction",
    "TorchEnsemble",
    "WMConfig",
    "default_checkpoint",
    "load_checkpoint",
    "load_world_model",
    "save_checkpoint",
]
