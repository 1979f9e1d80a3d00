"""One configuration object for the executor; every tolerance sits next to its meaning."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from enum import Enum

from uamcts.errors import ConfigError, UnknownNameError


class GraspMode(str, Enum):
    """How a grasp holds.

    physical: friction between the finger pads and the object only (the object can slip out).
    assisted: after a grasp is verified by contact on BOTH finger pads, a weld between hand and
              object is switched on; it is switched off on release. No grasp is ever welded
              without that physical verification.
    """

    PHYSICAL = "physical"
    ASSISTED = "assisted"


@dataclass(frozen=True)
class SkillConfig:
    grasp_mode: GraspMode = GraspMode.PHYSICAL
    # Cartesian speeds of the hand and the base
    hand_speed: float = 0.35  # m/s
    hand_turn_speed: float = 1.5  # rad/s
    base_speed: float = 0.8  # m/s
    base_turn_speed: float = 1.6  # rad/s
    # IK: spacing of solved waypoints along a Cartesian path, and the residual that counts as
    # "unreachable"
    ik_step: float = 0.025  # m between solved waypoints
    ik_position_tol: float = 0.012  # m
    ik_orientation_tol: float = 0.08  # rad
    ik_max_iters: int = 40
    # tracking: a motion has converged when the hand is this close to its final target
    settle_position_tol: float = 0.012  # m
    settle_timeout: float = 1.5  # s allowed after a path to converge, else "timeout"
    base_settle_tol: float = 0.03  # m (and 3x that in radians)
    # collision: a robot-fixture contact outside the target fixture pressing harder than this
    # (newtons), or penetrating deeper than collision_depth (metres)
    collision_force: float = 25.0
    target_force_factor: float = 6.0  # contacts with the action's own fixture count above 6x that
    collision_depth: float = 0.006
    # the monitors (contacts, drops, NaN) run this often in simulated time, whatever the physics
    # step: every 4 steps of 2 ms when the skills were validated, every 2 of the 4 ms step now,
    # so that a brief knock is caught as often as before
    monitor_seconds: float = 0.008
    # the grasp: approach and lift distances
    approach_height: float = 0.10  # m above a grasp or place point
    lift_height: float = 0.06  # m lifted after a pick / above the support when carrying
    max_primitive_seconds: float = 40.0  # simulated time budget of one primitive

    def __post_init__(self) -> None:
        if not isinstance(self.grasp_mode, GraspMode):
            try:
                object.__setattr__(self, "grasp_mode", GraspMode(self.grasp_mode))
            except ValueError:
                raise UnknownNameError("grasp mode", self.grasp_mode, [m.value for m in GraspMode]) from None
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v <= 0:
                raise ConfigError(f"SkillConfig.{f.name} must be positive, got {v}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["grasp_mode"] = self.grasp_mode.value
        return d
