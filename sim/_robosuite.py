"""Import robosuite quietly.

robosuite prints warnings at import time about optional extras we do not use (a private macro
file, robosuite_models, its own mink-based whole-body IK). They are noise for our users, so the
import happens with logging muted; robosuite's logger is then left at ERROR.
"""

from __future__ import annotations

import logging

_previous = logging.root.manager.disable
logging.disable(logging.WARNING)
try:
    import robosuite  # noqa: F401
    from robosuite.models import MujocoWorldBase  # noqa: F401
    from robosuite.models.bases import NullMobileBase, OmronMobileBase  # noqa: F401
    from robosuite.models.grippers import gripper_factory  # noqa: F401
    from robosuite.models.robots import create_robot  # noqa: F401
finally:
    logging.disable(_previous)
logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
