"""Robot models: a robosuite arm on a mobile base, by name.

The arm is a parameter so other robosuite arms can carry the same skills. Each entry names the
robosuite arm class, its gripper, a home configuration that keeps the hand above counter height,
and the torso height that puts the shoulder where counters, shelves and drawers are reachable;
and what differs for that arm: where it stands before each fixture (``station_offset``), narrower
joint ranges for planning, which joints make its elbow and forearm, and whether the expert sweep
has validated the skills on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uamcts.errors import ConfigError, UnknownNameError


@dataclass(frozen=True)
class RobotSpec:
    name: str  # our name, used on the CLI
    arm: str  # robosuite arm class
    gripper: str  # robosuite gripper class
    home: tuple[float, ...]  # arm joint configuration at rest (hand up, in front)
    # Omron torso lift, kept a centimetre inside its 0..0.34 m travel: a torso on its limit made
    # the IK's quadratic program infeasible (mink's ConfigurationLimit covers every joint)
    torso_height: float = 0.2
    # IK seeds for frontal (horizontal-approach) grasps; the executor also tries home and the
    # current configuration
    front_seeds: tuple[tuple[float, ...], ...] = ()
    # (back, right) metres the base stands from each fixture's station (measured with the
    # Panda), so the shoulder stands where the Panda's does: see Layout.station_offset
    station_offset: tuple[float, float] = (0.0, 0.0)
    # (station, back, right) for single stations where this arm stands elsewhere than at the rest
    station_offsets: tuple[tuple[str, float, float], ...] = ()
    # planning limits, (joint index, low, high) radians, narrower than the arm's own: IK and
    # joint targets stay inside them (a UR5e's joints turn two full turns, and IK from a random
    # start lands in branches with the shoulder turned over backwards)
    planning_limits: tuple[tuple[int, float, float], ...] = ()
    # the arm joints whose bodies run along the elbow and forearm (kept clear of a swinging
    # door); the wrist is at the handle by design. A 7-joint arm: the third to fifth; a UR
    # arm, whose upper arm and forearm are the bodies of its second and third joints: 1-3
    elbow_joints: tuple[int, ...] = (2, 3, 4)
    # the expert sweep meets the skills' targets with this arm (docs/skills.md, "Robots"); the
    # CLI says so when an arm that does not is chosen
    validated: bool = False

    def station_offsets_by_name(self) -> dict[str, tuple[float, float]]:
        return {name: (back, right) for name, back, right in self.station_offsets}

    def __post_init__(self):
        low, high = TORSO_TRAVEL
        if not low + TORSO_MARGIN <= self.torso_height <= high - TORSO_MARGIN:
            raise ConfigError(f"robot {self.name}: torso_height must be in [{low + TORSO_MARGIN}, "
                              f"{high - TORSO_MARGIN}] m, got {self.torso_height}")


TORSO_TRAVEL = (0.0, 0.34)  # the Omron base's torso joint, metres
TORSO_MARGIN = 0.01

# Every arm but the Panda carries the Panda's hand (the skills' clearances, wall margins and hand
# spans were measured with it); their homes and frontal seeds are the IK solutions for the
# Panda's home and frontal-seed hand poses, with the torso raised to the Panda's shoulder height
# (python benchmarks/fit_arm_postures.py ARM). docs/skills.md, "Robots", has what works on each.
ROBOTS: dict[str, RobotSpec] = {
    "Panda": RobotSpec(
        "Panda", "Panda", "PandaGripper",
        validated=True,
        home=(0.0, -1.0, 0.0, -2.6, 0.0, 1.7, 0.785),  # tucked: hand 0.27 m ahead, 1.35 m up
        front_seeds=(
            (0.0, 0.0, 0.0, -1.8, 0.0, 0.3, -0.785),
            (0.0, -0.2, 0.0, -1.75, 0.0, 0.1, 0.785),
            (0.0, -0.3, 0.0, -2.2, 0.0, 0.4, 2.356),
            (0.0, 0.3, 0.0, -2.0, 0.0, 2.2, 0.785),
        ),
    ),
    "UR5e": RobotSpec(
        "UR5e", "UR5e", "PandaGripper",
        validated=True,
        # the branch with the upper arm on the right (python benchmarks/fit_arm_postures.py UR5e
        # --elbow-side right --planning-limit 1,-3.14,0): its shoulder offset puts the upper arm
        # 19 cm to one side, and on the left (robosuite's own branch) it met the fridge door,
        # which swings open towards the robot's left, on the way back to the station
        home=(-2.58, -0.86, -2.23, -1.54, 1.52, -1.02),
        torso_height=0.33,  # its shoulder stands 4 cm below the Panda's
        front_seeds=(
            (-2.85, -1.71, -1.59, -2.91, 1.86, -3.12),
            (-2.80, -1.52, -1.51, -3.12, 1.91, -1.53),
            (-2.77, -1.48, -1.90, -2.83, 1.94, 0.03),
            (-2.92, -2.05, -1.83, -0.94, 1.59, -1.35),
        ),
        planning_limits=((1, -3.14, 0.0),),
        elbow_joints=(1, 2, 3),
    ),
    "Kinova3": RobotSpec(
        "Kinova3", "Kinova3", "PandaGripper",
        home=(-0.05, -0.16, -0.05, 1.84, 0.00, 1.36, -1.66),
        torso_height=0.248,
        front_seeds=(
            (0.51, 1.37, -2.04, 1.28, -0.41, 2.23, -2.16),
            (-0.67, 1.09, 1.96, 1.37, 0.63, 2.23, 0.46),
            (-0.81, 0.99, 1.52, 1.76, 0.36, 2.23, -1.81),
            (-0.05, 0.87, 0.02, 1.14, -0.02, 1.23, -1.60),
        ),
    ),
    "Sawyer": RobotSpec(
        "Sawyer", "Sawyer", "PandaGripper",
        validated=True,
        home=(0.04, -2.03, -0.49, 1.93, -0.17, 1.53, -1.81),
        torso_height=0.216,
        # its shoulder stands 8 cm ahead of the Panda's and 5 cm to the left, and its upper
        # arm bulges 7 cm further left (at the Panda's fridge spot it met the open door on
        # every IK branch): 8 cm back and 12 cm right
        station_offset=(0.08, 0.12),
        front_seeds=(
            (0.15, -1.21, -0.52, 1.43, -0.84, 2.70, -3.96),
            (0.46, -1.36, -0.66, 1.27, -1.51, 2.97, -3.06),
            (-0.17, -1.62, -0.16, 1.91, -0.76, 2.66, -0.55),
            (-0.25, -1.07, -0.02, 1.74, -0.02, 1.00, -1.66),
        ),
    ),
    "XArm7": RobotSpec(
        "XArm7", "XArm7", "PandaGripper",
        home=(0.01, -0.78, -0.00, 0.66, -0.00, 1.34, 3.14),
        torso_height=0.266,
        front_seeds=(
            (0.03, 0.13, -0.04, 1.50, -0.01, 2.88, 1.56),
            (-0.71, -0.10, 0.70, 1.56, -0.20, 3.09, 2.88),
            (-1.48, -0.93, 1.18, 0.96, -0.48, 2.50, 3.40),
            (-0.01, 0.61, 0.01, 1.47, -0.01, 0.96, 3.15),
        ),
    ),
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


def _validated_names() -> str:
    return ", ".join(n for n, s in ROBOTS.items() if s.validated)


def robot_help() -> str:
    """The CLI's --robot help: every arm, and which the skills are validated on."""
    return f"robot arm: {', '.join(ROBOT_NAMES)} (default: {DEFAULT_ROBOT}; the skills are validated on {_validated_names()})"


def unvalidated_robot_note(name: str) -> str | None:
    """One line for the CLI's stderr when ``name`` is an arm the skills do not yet work on."""
    if robot_spec(name).validated:
        return None
    return (f"note: the skills are not validated on the {name} yet (they are on {_validated_names()}); "
            f"expect failed primitives (docs/skills.md, \"Robots\")")


def note_unvalidated_robot(name: str) -> None:
    """Print :func:`unvalidated_robot_note` to stderr, if there is one (the CLI commands)."""
    import sys

    note = unvalidated_robot_note(name)
    if note:
        print(note, file=sys.stderr)


def build_robot_model(name: str):
    """The robosuite robot model (arm + Omron mobile base + gripper), not yet merged."""
    # robosuite is imported here, not at the top: the CLI reads the specs for its help text
    import uamcts.sim._robosuite  # noqa: F401  (quiet import first)
    from robosuite.models.bases import OmronMobileBase
    from robosuite.models.grippers import gripper_factory
    from robosuite.models.robots import create_robot

    spec = robot_spec(name)
    robot = create_robot(spec.arm, idn=0)
    robot.add_base(OmronMobileBase(idn=0))
    robot.add_gripper(gripper_factory(spec.gripper, idn=0))
    robot.set_base_xpos(np.zeros(3))
    return robot
