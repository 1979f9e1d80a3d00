"""Robot models: a robosuite arm on a mobile base, by name.

The arm is a parameter so other robosuite arms can carry the same skills. Each entry names the
robosuite arm class, its gripper, a home configuration that keeps the hand above counter height,
and the torso height that puts the shoulder where counters, shelves and drawers are reachable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import uamcts.scenes._robosuite  # noqa: F401  (quiet import first)
from robosuite.models.bases import OmronMobileBase
from robosuite.models.grippers import gripper_factory
from robosuite.models.robots import create_robot

from uamcts.errors import UnknownNameError


@dataclass(frozen=True)
class RobotSpec:
    name: str  # our name, used on the CLI
    arm: str  # robosuite arm class
    gripper: str  # robosuite gripper class
    home: tuple[float, ...]  # arm joint configuration at rest (hand up, in front)
    torso_height: float = 0.2  # Omron torso lift, 0..0.34 m
    # IK seeds for frontal (horizontal-approach) grasps; the executor also tries home and the
    # current configuration
    front_seeds: tuple[tuple[float, ...], ...] = ()


ROBOTS: dict[str, RobotSpec] = {
    "Panda": RobotSpec(
        "Panda", "Panda", "PandaGripper",
        home=(0.0, -1.0, 0.0, -2.6, 0.0, 1.7, 0.785),  # tucked: hand 0.27 m ahead, 1.35 m up
        front_seeds=(
            (0.0, 0.0, 0.0, -1.8, 0.0, 0.3, -0.785),
            (0.0, -0.2, 0.0, -1.75, 0.0, 0.1, 0.785),
            (0.0, -0.3, 0.0, -2.2, 0.0, 0.4, 2.356),
            (0.0, 0.3, 0.0, -2.0, 0.0, 2.2, 0.785),
        ),
    ),
    "UR5e": RobotSpec(
        "UR5e", "UR5e", "Robotiq85Gripper",
        home=(0.0, -1.7, 1.9, -1.77, -1.57, 0.0),
    ),
    "Kinova3": RobotSpec(
        "Kinova3", "Kinova3", "Robotiq85Gripper",
        home=(0.0, 0.6, 3.14, -2.2, 0.0, -0.9, 1.57),
    ),
    # carrying the Panda's hand (the skills' clearances and wall margins were measured with it);
    # its home and frontal seeds solved by IK for the Panda's home and frontal-seed hand poses
    "IIWA": RobotSpec(
        "IIWA", "IIWA", "PandaGripper",
        home=(0.04, -0.37, 0.03, -2.09, 0.0, 1.32, 0.06),
        front_seeds=(
            (-0.65, 1.69, 2.22, -1.68, 0.27, 2.09, 0.72),
            (-0.85, 1.26, 2.13, -1.71, 0.57, 2.09, 2.05),
            (-2.11, -1.50, 1.14, -2.00, -0.38, 2.09, -0.37),
            (0.03, 0.75, 0.01, -1.43, 0.0, 1.07, 0.03),
        ),
    ),
}
ROBOT_NAMES: tuple[str, ...] = tuple(ROBOTS)
DEFAULT_ROBOT = "Panda"


def robot_spec(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise UnknownNameError("robot", name, ROBOT_NAMES)
    return ROBOTS[name]


def build_robot_model(name: str):
    """The robosuite robot model (arm + Omron mobile base + gripper), not yet merged."""
    spec = robot_spec(name)
    robot = create_robot(spec.arm, idn=0)
    robot.add_base(OmronMobileBase(idn=0))
    robot.add_gripper(gripper_factory(spec.gripper, idn=0))
    robot.set_base_xpos(np.zeros(3))
    return robot
