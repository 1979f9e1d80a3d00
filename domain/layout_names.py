"""The kitchen layouts' names, without building anything.

Validating ``--layout`` (``uamcts tasks``, the agent's config, the symbolic world) needs only
these names; ``uamcts.sim.layouts`` holds the layouts themselves and imports robosuite's
modelling API (0.6-3 s). It checks at import that its layouts are exactly these.
"""

from __future__ import annotations

LAYOUT_NAMES: tuple[str, ...] = ("galley", "l_shape", "island")
DEFAULT_LAYOUT = "galley"

__all__ = ["DEFAULT_LAYOUT", "LAYOUT_NAMES"]
