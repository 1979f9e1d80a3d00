"""The discrete primitives as motions in physics, one module per kind of motion.

Each primitive is a function ``(ctx, target) -> MotionFailure | None`` that moves the robot
through the kitchen. Preconditions are checked by the executor before a primitive runs; the
primitives themselves fail only physically (collision, drop, unreachable, timeout, unstable).

Frames: at a station the robot faces ``f`` (the base's forward direction, ``hand.base_axes``)
with ``left`` to its left. Grasps are top-down (approach -z) for objects and levers, and frontal
(approach along the fixture's inward normal) for door and drawer handles, knobs and buttons.

Work offsets: some fixtures are too close to the arm at the station for the motion they need (a
door handle swinging towards the robot, a drawer pulled out, a knob on the front panel); there
the base backs off by ``WORK_BACKOFF`` metres for the primitive and returns to the station after.
"""

from uamcts.skills.primitives.appliances import toggle_off, toggle_on
from uamcts.skills.primitives.cutting import slice_object
from uamcts.skills.primitives.doors import close_fixture, open_fixture
from uamcts.skills.primitives.pick import pickup
from uamcts.skills.primitives.place import put
from uamcts.skills.primitives.stations import navigate

__all__ = ["close_fixture", "navigate", "open_fixture", "pickup", "put", "slice_object",
           "toggle_off", "toggle_on"]
