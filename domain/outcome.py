"""The result of executing one primitive: never an exception, always an Outcome."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import Enum


class Violation(str, Enum):
    """Why a primitive failed. Each one counts as a feasibility violation in Table I."""

    PRECONDITION = "precondition"  # hand not empty, container closed, not at the station, ...
    COLLISION = "collision"  # robot-fixture contact outside the target
    DROP = "drop"  # grasp lost while carrying
    UNREACHABLE = "unreachable"  # IK residual above tolerance
    TIMEOUT = "timeout"  # the motion did not converge in its time budget
    SIM_UNSTABLE = "sim_unstable"  # NaN or MuJoCo warnings
    SLIP = "slip"  # a held object moved in the hand beyond its tolerance (friction grasps)


@dataclass(frozen=True)
class Outcome:
    success: bool
    violation: Violation | None = None
    detail: str = ""  # one human-readable reason, e.g. "microwave is closed"
    physics_steps: int = 0
    # wall time is a measurement, not part of what happened: equal outcomes compare equal
    wall_time_s: float = field(default=0.0, compare=False)

    def __post_init__(self) -> None:
        if self.success and self.violation is not None:
            raise ValueError("a successful outcome has no violation")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["violation"] = self.violation.value if self.violation else None
        return d
