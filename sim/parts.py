"""Building blocks for fixtures and objects on robosuite's modelling API.

A :class:`Part` is one rigid body (a robosuite ``CompositeObject``) made of primitive geoms, with
optional joint, sites and regions. Fixtures are a few parts placed in a module frame; movable
objects are one part with a free joint. Names follow one scheme, so detectors and skills find
things without string guessing:

    body   "<part>_root"      geom  "<part>_<geom>"      site  "<part>_<site>"
    joint  "<part>_<joint>"
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import uamcts.sim._robosuite  # noqa: F401  (quiet import first)
from robosuite.models.objects import CompositeObject

from uamcts.sim.geometry import Pose2D, yaw_quat


@dataclass(frozen=True)
class RegionSpec:
    """A box in a part's frame that defines "in" (container) or "on" (surface) for a receptacle.

    For a surface the box starts at the support plane and extends ``half[2] * 2`` upwards.
    """

    receptacle: str
    center: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass(frozen=True)
class JointSpec:
    """A fixture joint; ``open_value`` is the joint value that normalises to 1 (open / on)."""

    role: str  # "door", "drawer", "button", "knob", "lever"
    kind: str  # "hinge" or "slide"
    axis: tuple[float, float, float]
    pos: tuple[float, float, float]
    range: tuple[float, float]
    open_value: float
    damping: float = 1.0
    stiffness: float = 0.0  # a spring back to 0 (buttons)
    frictionloss: float = 0.0


@dataclass
class Part:
    name: str
    geoms: list[dict] = field(default_factory=list)
    sites: list[dict] = field(default_factory=list)
    regions: list[RegionSpec] = field(default_factory=list)
    joint: JointSpec | None = None
    free: bool = False  # a movable object with a free joint
    density: float = 500.0
    friction: tuple[float, float, float] = (1.0, 0.005, 0.0001)
    condim: int = 3  # contact dimensionality of its geoms (4: with torsional friction)

    # -- geometry --------------------------------------------------------------------------
    def box(self, gname, center, half, rgba, visual_only=False, friction=None):
        self.geoms.append(
            dict(
                name=gname,
                type="box",
                size=list(half),
                pos=list(center),
                rgba=list(rgba),
                visual=visual_only,
                friction=friction,
            )
        )
        return self

    def cylinder(self, gname, center, radius, half_height, rgba, visual_only=False, quat=None):
        self.geoms.append(
            dict(
                name=gname,
                type="cylinder",
                size=[radius, half_height],
                pos=list(center),
                rgba=list(rgba),
                visual=visual_only,
                quat=quat,
            )
        )
        return self

    def sphere(self, gname, center, radius, rgba, visual_only=False):
        self.geoms.append(
            dict(
                name=gname,
                type="sphere",
                size=[radius],
                pos=list(center),
                rgba=list(rgba),
                visual=visual_only,
            )
        )
        return self

    def site(self, sname, pos, size=0.01, rgba=(0, 1, 0, 0)):
        self.sites.append(
            dict(name=sname, pos=" ".join(map(str, pos)), size=str(size), rgba=" ".join(map(str, rgba)))
        )
        return self

    def region(self, receptacle, center, half):
        self.regions.append(RegionSpec(receptacle, tuple(center), tuple(half)))
        return self

    # -- robosuite model -------------------------------------------------------------------
    def build(self) -> CompositeObject:
        if not self.geoms:
            raise ValueError(f"part {self.name} has no geoms")
        extent = np.zeros(3)
        for g in self.geoms:
            size = np.array(g["size"], dtype=float)
            half = size if g["type"] == "box" else np.array([size[0], size[0], size[-1]])
            extent = np.maximum(extent, np.abs(np.array(g["pos"])) + half)
        joints = None
        if self.free:
            joints = [{"type": "free", "name": "free", "damping": "0.0005"}]
        elif self.joint is not None:
            j = self.joint
            joints = [
                {
                    "type": j.kind,
                    "name": j.role,
                    "axis": " ".join(map(str, j.axis)),
                    "pos": " ".join(map(str, j.pos)),
                    "range": f"{j.range[0]} {j.range[1]}",
                    "limited": "true",
                    "damping": str(j.damping),
                    "stiffness": str(j.stiffness),
                    "frictionloss": str(j.frictionloss),
                    "armature": "0.01",
                }
            ]
        sites = [dict(s, type="sphere") for s in self.sites]
        for r in self.regions:
            sites.append(
                dict(
                    name=f"region_{r.receptacle}",
                    type="box",
                    pos=" ".join(map(str, r.center)),
                    size=" ".join(map(str, r.half)),
                    rgba="0 0 1 0",
                )
            )
        obj = CompositeObject(
            name=self.name,
            total_size=list(extent),
            geom_types=[g["type"] for g in self.geoms],
            geom_sizes=[g["size"] for g in self.geoms],
            geom_locations=[g["pos"] for g in self.geoms],
            geom_quats=[g.get("quat") for g in self.geoms],
            geom_names=[g["name"] for g in self.geoms],
            geom_rgbas=[g["rgba"] for g in self.geoms],
            geom_frictions=[g.get("friction") or list(self.friction) for g in self.geoms],
            geom_condims=[self.condim] * len(self.geoms),
            density=self.density,
            locations_relative_to_center=True,
            joints=joints,
            sites=sites,
            obj_types=["visual" if g["visual"] else "all" for g in self.geoms],
            solref=(0.01, 1.0),
        )
        return obj


@dataclass
class PlacedPart:
    """A part with its pose in the world (fixtures) or its initial pose (objects)."""

    part: Part
    pos: np.ndarray
    yaw: float

    def build(self) -> CompositeObject:
        obj = self.part.build()
        body = obj.get_obj()
        body.set("pos", " ".join(f"{v:.5f}" for v in self.pos))
        body.set("quat", " ".join(f"{v:.6f}" for v in yaw_quat(self.yaw)))
        return obj


def place(part: Part, frame: Pose2D, local_pos, local_yaw: float = 0.0) -> PlacedPart:
    return PlacedPart(part, frame.apply(local_pos), frame.compose_yaw(local_yaw))
