"""Kitchen fixtures as modules: each one a few :class:`Part` s in a module frame.

Module frame: origin at the centre of the module's front edge on the floor; +x to the right when
facing it, +y into the module (towards the wall), +z up. Every fixture names its station pose in
that frame (where the robot base stands to work with it), its regions (receptacles), its
articulated joints and its interaction sites (handle, button, knob, lever tip).

Dimensions are chosen for a Panda on robosuite's Omron mobile base (arm base 0.9 m above the
floor, wheeled base reaching 0.15 m ahead of the arm and 0.55 m behind it): counter tops at
0.9 m, interiors no deeper than 0.55 m from the front, doors narrow enough to swing past the base.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uamcts.sim.parts import JointSpec, Part

COUNTER_HEIGHT = 0.9
COUNTER_DEPTH = 0.6
TOP_THICKNESS = 0.04
# "on" regions start at the support plane and reach this high: tall enough for a mug or a pan.
SURFACE_REGION_HALF_HEIGHT = 0.12
# The robot's arm base stands this far in front of a module (wheeled base front 0.15 m ahead).
STATION_STANDOFF = 0.32
# Objects are placed (initially, and by Put) in the front part of a region, at most this deep
# from its front face: the back of a fridge shelf is out of an arm's reach from the aisle.
PLACEMENT_DEPTH = 0.26
# ...and shallower in roofed cupboards, where the forearm has to stay under the roof (measured
# in the cabinet: mugs 0.16 m into this band, 0.24 m behind the opening, were reached at no hand
# pitch without the arm meeting the roof or the open door; within 0.12 m the T1 sweep's were)
PLACEMENT_DEPTH_ROOFED = {"cabinet": 0.12, "microwave": 0.18, "fridge": 0.22}


def placement_depth(receptacle: str) -> float:
    return PLACEMENT_DEPTH_ROOFED.get(receptacle, PLACEMENT_DEPTH)
# In walled receptacles a hand comes down between the walls: objects are placed at least this far
# from them, (across, in depth) metres (the open Panda hand spans 0.22 m along its fingers, which
# close across the reach inside cupboards). The drawer's were 6 cm both ways: a knife 6 cm from the
# tray's side or front could be taken only with the hand rolled 35 degrees, whose lower edge then
# scraped the floor and dragged the tray onto the wrist (3 of 40 T2/T3 expert episodes).
PLACEMENT_WALL_MARGIN = {
    "sink_basin": (0.095, 0.095),
    "drawer": (0.10, 0.08),
    "microwave": (0.13, 0.05),
    "cabinet": (0.13, 0.05),
    "fridge": (0.16, 0.05),
}

# Receptacles whose starting contents are set down in the corners (of a few random spots, the one
# nearest a corner), as a tidy sink is loaded: the rest stays free for a large object put in later.
# Measured: a cup left near the basin's middle leaves no spot where the pan (26 cm long, held by
# the end of its handle, the hand coming straight down beside it) fits; packed "towards the walls"
# (the spot furthest from the middle along either axis) a cup in the middle of the front wall still
# left the pan one turn, with the hand under the faucet's spout (T5 seeds 1, 4 of 0-19).
PACKED_INTO_CORNERS = {"sink_basin": 12}  # receptacle -> spots drawn for each object


@dataclass(frozen=True)
class Style:
    """Colours of one kitchen; sampled per episode from the seed."""

    carcass: tuple = (0.82, 0.80, 0.76, 1.0)
    top: tuple = (0.35, 0.33, 0.32, 1.0)
    metal: tuple = (0.70, 0.72, 0.75, 1.0)
    handle: tuple = (0.15, 0.15, 0.16, 1.0)
    wood: tuple = (0.55, 0.38, 0.22, 1.0)
    appliance: tuple = (0.93, 0.93, 0.95, 1.0)


@dataclass
class ArticulationSpec:
    """An articulated joint of a fixture and what it means in the vocabulary."""

    part: str  # part name; the joint is "<part>_<role>"
    joint: JointSpec
    feature: str  # State feature it feeds, e.g. "fridge.joint" or "faucet.control"
    handle_site: str  # site the skill grasps or pushes: "<part>_<site>"

    @property
    def joint_name(self) -> str:
        return f"{self.part}_{self.joint.role}"


@dataclass
class Fixture:
    name: str  # == its station name
    width: float
    depth: float
    parts: list[tuple[Part, tuple, float]] = field(default_factory=list)  # part, local pos, yaw
    articulations: list[ArticulationSpec] = field(default_factory=list)
    station: tuple[float, float, float] = (0.0, -STATION_STANDOFF, math.pi / 2)
    # visual geoms whose alpha shows an appliance state: appliance -> geom name
    indicators: dict[str, str] = field(default_factory=dict)

    def add(self, part: Part, pos=(0.0, 0.0, 0.0), yaw: float = 0.0) -> Part:
        self.parts.append((part, tuple(pos), yaw))
        return part


# --------------------------------------------------------------------------------------------
# Shared pieces
# --------------------------------------------------------------------------------------------


def _base_cabinet(fx: Fixture, style: Style, solid_to: float, top: bool = True) -> Part:
    """A base cabinet block from the floor to ``solid_to`` and (optionally) a full counter top."""
    w, d = fx.width, COUNTER_DEPTH
    p = Part(f"{fx.name}_carcass")
    p.box("block", (0, d / 2, solid_to / 2), (w / 2, d / 2, solid_to / 2), style.carcass)
    if top:
        z = COUNTER_HEIGHT - TOP_THICKNESS / 2
        p.box("top", (0, d / 2, z), (w / 2, d / 2, TOP_THICKNESS / 2), style.top)
    return fx.add(p)


def _surface_region(part: Part, receptacle: str, cx: float, cy: float, hx: float, hy: float, z0):
    h = SURFACE_REGION_HALF_HEIGHT
    part.region(receptacle, (cx, cy, z0 + h), (hx, hy, h))


def _handle_bar(part: Part, x: float, y: float, z: float, vertical: bool, style: Style, name="handle"):
    """A bar handle standing 4 cm proud of a face at y; the site marks its grasp point."""
    half = (0.008, 0.008, 0.06) if vertical else (0.06, 0.008, 0.008)
    part.box(name, (x, y - 0.04, z), half, style.handle)
    off = 0.045
    for i, s in enumerate((-1, 1)):
        pos = (x, y - 0.02, z + s * off) if vertical else (x + s * off, y - 0.02, z)
        part.box(f"{name}_post{i}", pos, (0.006, 0.02, 0.006), style.handle)
    part.site(name, (x, y - 0.04, z))


def _hinged_box(
    fx: Fixture,
    style: Style,
    receptacle: str,
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    z0: float,
    z1: float,
    wall: float,
    colour,
    door_colour,
    max_angle: float,
) -> tuple[Part, Part]:
    """An open-fronted box with a door hinged on its left front edge (opens towards the robot)."""
    shell = Part(f"{receptacle}_shell")
    cx, w2 = (x0 + x1) / 2, (x1 - x0) / 2
    d2 = (y1 - y0) / 2
    cy = (y0 + y1) / 2
    shell.box("bottom", (cx, cy, z0 + wall / 2), (w2, d2, wall / 2), colour)
    shell.box("roof", (cx, cy, z1 - wall / 2), (w2, d2, wall / 2), colour)
    shell.box("left", (x0 + wall / 2, cy, (z0 + z1) / 2), (wall / 2, d2, (z1 - z0) / 2), colour)
    shell.box("right", (x1 - wall / 2, cy, (z0 + z1) / 2), (wall / 2, d2, (z1 - z0) / 2), colour)
    shell.box("back", (cx, y1 - wall / 2, (z0 + z1) / 2), (w2, wall / 2, (z1 - z0) / 2), colour)
    inner_h = (z1 - z0) / 2 - wall
    shell.region(
        receptacle,
        (cx, cy + wall / 2, (z0 + z1) / 2),
        (w2 - wall - 0.005, d2 - wall / 2 - 0.01, inner_h),
    )
    fx.add(shell)

    # The door body sits at the hinge; its geoms extend along +x. Positive angle opens (the
    # free edge swings towards -y, the aisle).
    door_w = x1 - x0
    t = 0.02
    door = Part(f"{receptacle}_door", density=300)
    door.joint = JointSpec(
        role="hinge",
        kind="hinge",
        axis=(0, 0, -1),
        pos=(0, 0, 0),
        range=(0.0, max_angle),
        open_value=max_angle,
        damping=2.0,
        # a stiff hinge, as on real appliances: a door stays where it is left when brushed
        frictionloss=2.0,
    )
    door.box("panel", (door_w / 2, -t / 2, 0), (door_w / 2, t / 2, (z1 - z0) / 2), door_colour)
    _handle_bar(door, door_w - 0.05, -t, 0.0, vertical=True, style=style)
    fx.add(door, (x0, y0, (z0 + z1) / 2))
    fx.articulations.append(
        ArticulationSpec(door.name, door.joint, f"{receptacle}.joint", f"{door.name}_handle")
    )
    return shell, door


# --------------------------------------------------------------------------------------------
# The fixtures
# --------------------------------------------------------------------------------------------


def fridge(style: Style) -> Fixture:
    fx = Fixture("fridge", width=1.0, depth=0.65)
    body = Part("fridge_body")
    # freezer block below the fresh-food compartment; the compartment floor is the shelf
    body.box("freezer", (-0.2, 0.325, 0.44), (0.3, 0.325, 0.44), style.appliance)
    fx.add(body)
    _hinged_box(
        fx, style, "fridge", -0.5, 0.1, 0.0, 0.65, 0.88, 1.45, 0.03,
        style.appliance, style.appliance, max_angle=1.75,
    )
    side = Part("fridge_side_counter")
    side.box("block", (0.3, 0.3, 0.43), (0.2, 0.3, 0.43), style.carcass)
    side.box("top", (0.3, 0.3, COUNTER_HEIGHT - 0.02), (0.2, 0.3, 0.02), style.top)
    _surface_region(side, "counter_fridge", 0.3, 0.28, 0.16, 0.22, COUNTER_HEIGHT)
    fx.add(side)
    fx.station = (0.1, -STATION_STANDOFF - 0.05, math.pi / 2)
    return fx


def drawer_unit(style: Style) -> Fixture:
    fx = Fixture("drawer", width=0.8, depth=COUNTER_DEPTH)
    w, d = fx.width, COUNTER_DEPTH
    carcass = Part("drawer_carcass")
    carcass.box("block", (0, d / 2, 0.34), (w / 2, d / 2, 0.34), style.carcass)
    for i, x in enumerate((-w / 2 + 0.015, w / 2 - 0.015)):
        carcass.box(f"side{i}", (x, d / 2, 0.77), (0.015, d / 2, 0.09), style.carcass)
    carcass.box("back", (0, d - 0.015, 0.77), (w / 2, 0.015, 0.09), style.carcass)
    carcass.box("top", (0, d / 2, COUNTER_HEIGHT - 0.02), (w / 2, d / 2, 0.02), style.top)
    _surface_region(carcass, "counter_drawer", 0, 0.28, 0.34, 0.22, COUNTER_HEIGHT)
    fx.add(carcass)

    tray = Part("drawer_tray", density=300)
    travel = 0.34
    tray.joint = JointSpec(
        role="slide", kind="slide", axis=(0, -1, 0), pos=(0, 0, 0), range=(0.0, travel),
        open_value=travel, damping=5.0, frictionloss=1.0,
    )
    tw, td = w / 2 - 0.035, 0.27
    tray.box("floor", (0, td, 0.695), (tw, td - 0.01, 0.008), style.wood)
    tray.box("front", (0, 0.01, 0.77), (w / 2 - 0.02, 0.01, 0.085), style.carcass)
    tray.box("left", (-tw, td, 0.75), (0.008, td - 0.01, 0.05), style.wood)
    tray.box("right", (tw, td, 0.75), (0.008, td - 0.01, 0.05), style.wood)
    tray.box("rear", (0, 2 * td - 0.01, 0.75), (tw, 0.008, 0.05), style.wood)
    # a vertical pull: the fingers close sideways, so the hand spreads along the counter's edge
    # instead of up into it
    _handle_bar(tray, 0.0, 0.0, 0.765, vertical=True, style=style)
    tray.region("drawer", (0, 0.17, 0.76), (tw - 0.02, 0.13, 0.06))
    fx.add(tray)
    fx.articulations.append(
        ArticulationSpec(tray.name, tray.joint, "drawer.joint", f"{tray.name}_handle")
    )
    fx.station = (0.0, -STATION_STANDOFF - 0.12, math.pi / 2)
    return fx


def sink(style: Style) -> Fixture:
    fx = Fixture("sink", width=0.8, depth=COUNTER_DEPTH)
    w, d = fx.width, COUNTER_DEPTH
    # a shallow basin (12 cm): the forearm must pass over the front strip while the hand is down in it
    bx0, bx1, by0, by1, bz = -0.35, 0.05, 0.06, 0.42, 0.78
    p = Part("sink_carcass")
    p.box("block", (0, d / 2, 0.35), (w / 2, d / 2, 0.35), style.carcass)
    zt = COUNTER_HEIGHT - 0.02
    p.box("top_front", (0, by0 / 2, zt), (w / 2, by0 / 2, 0.02), style.top)
    p.box("top_back", (0, (by1 + d) / 2, zt), (w / 2, (d - by1) / 2, 0.02), style.top)
    p.box("top_left", ((-w / 2 + bx0) / 2, (by0 + by1) / 2, zt), ((bx0 + w / 2) / 2, (by1 - by0) / 2, 0.02), style.top)
    p.box("top_right", ((bx1 + w / 2) / 2, (by0 + by1) / 2, zt), ((w / 2 - bx1) / 2, (by1 - by0) / 2, 0.02), style.top)
    cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
    p.box("basin_floor", (cx, cy, bz - 0.01), ((bx1 - bx0) / 2, (by1 - by0) / 2, 0.01), style.metal)
    hz = (COUNTER_HEIGHT - 0.04 - bz) / 2
    zc = bz + hz
    p.box("basin_l", (bx0 + 0.005, cy, zc), (0.005, (by1 - by0) / 2, hz), style.metal)
    p.box("basin_r", (bx1 - 0.005, cy, zc), (0.005, (by1 - by0) / 2, hz), style.metal)
    p.box("basin_f", (cx, by0 + 0.005, zc), ((bx1 - bx0) / 2, 0.005, hz), style.metal)
    p.box("basin_b", (cx, by1 - 0.005, zc), ((bx1 - bx0) / 2, 0.005, hz), style.metal)
    p.region("sink_basin", (cx, cy, bz + 0.09), ((bx1 - bx0) / 2 - 0.015, (by1 - by0) / 2 - 0.015, 0.09))
    _surface_region(p, "counter_sink", 0.275, 0.28, 0.11, 0.2, COUNTER_HEIGHT)
    # faucet column and spout; the water is a visual cylinder whose alpha shows faucet on/off
    # on the right rim, half way back: the lever tip is 0.55 m from the robot's arm
    fxp, fyp = bx1 + 0.045, cy + 0.06
    p.cylinder("faucet_column", (fxp, fyp, COUNTER_HEIGHT + 0.12), 0.018, 0.12, style.metal)
    # a short spout: a long one overhangs the basin where the wrist has to go
    p.box("faucet_spout", (fxp - 0.045, fyp, COUNTER_HEIGHT + 0.23), (0.045, 0.011, 0.011), style.metal)
    p.cylinder("water", (fxp - 0.08, fyp, (COUNTER_HEIGHT + 0.23 + bz) / 2), 0.008,
               (COUNTER_HEIGHT + 0.23 - bz) / 2, (0.3, 0.55, 0.95, 0.0), visual_only=True)
    fx.add(p)
    fx.indicators["faucet"] = "sink_carcass_water"

    lever = Part("faucet_lever", density=300)
    # a single-handle mixer: lifting the lever (about a horizontal axis) turns the water on; it
    # never swings over the basin or the counter where a hand may be working
    lever.joint = JointSpec(
        role="hinge", kind="hinge", axis=(-1, 0, 0), pos=(0, 0, 0), range=(0.0, 0.9),
        open_value=0.9, damping=0.5, frictionloss=0.2,
    )
    lever.cylinder("hub", (0, 0, 0), 0.02, 0.012, style.metal)
    lever.box("arm", (0, -0.06, 0.0), (0.01, 0.06, 0.01), style.metal)
    lever.site("tip", (0, -0.11, 0.0))
    fx.add(lever, (fxp, fyp, COUNTER_HEIGHT + 0.255))
    fx.articulations.append(
        ArticulationSpec(lever.name, lever.joint, "faucet.control", f"{lever.name}_tip")
    )
    # closer than elsewhere: the basin floor is low and the arm reaches down into it
    fx.station = (-0.1, -STATION_STANDOFF + 0.02, math.pi / 2)
    return fx


def stove(style: Style) -> Fixture:
    fx = Fixture("stove", width=0.8, depth=COUNTER_DEPTH)
    p = _base_cabinet(fx, style, solid_to=COUNTER_HEIGHT - TOP_THICKNESS)
    for side, x in (("left", -0.2), ("right", 0.2)):
        p.cylinder(f"{side}_ring", (x, 0.33, COUNTER_HEIGHT + 0.002), 0.1, 0.002, (0.1, 0.1, 0.1, 1), visual_only=True)
        p.cylinder(f"{side}_glow", (x, 0.33, COUNTER_HEIGHT + 0.004), 0.08, 0.002, (0.95, 0.25, 0.05, 0.0), visual_only=True)
        _surface_region(p, f"burner_{side}", x, 0.33, 0.14, 0.14, COUNTER_HEIGHT)
        fx.indicators[f"burner_{side}"] = f"stove_carcass_{side}_glow"
        knob = Part(f"knob_{side}", density=300)
        # cooktop knobs on the counter's front strip, turning about the vertical: a top-down
        # grasp turns them with the wrist alone
        knob.joint = JointSpec(
            role="hinge", kind="hinge", axis=(0, 0, 1), pos=(0, 0, 0), range=(0.0, 1.6),
            open_value=1.6, damping=0.2, frictionloss=0.05,
        )
        knob.cylinder("dial", (0, 0, 0.008), 0.028, 0.008, style.handle)
        knob.box("fin", (0, 0, 0.03), (0.022, 0.006, 0.014), style.metal)
        knob.site("grip", (0, 0, 0.032))
        fx.add(knob, (x, 0.07, COUNTER_HEIGHT))
        fx.articulations.append(
            ArticulationSpec(knob.name, knob.joint, f"burner_{side}.control", f"{knob.name}_grip")
        )
    return fx


def microwave(style: Style) -> Fixture:
    fx = Fixture("microwave", width=0.8, depth=COUNTER_DEPTH)
    _base_cabinet(fx, style, solid_to=COUNTER_HEIGHT - TOP_THICKNESS)
    # tall enough inside (0.36 m) for a top-down grasp: the hand stands ~0.2 m above its grip
    z0, z1 = COUNTER_HEIGHT, COUNTER_HEIGHT + 0.4
    shell, _ = _hinged_box(
        fx, style, "microwave", -0.38, 0.0, 0.12, 0.52, z0, z1, 0.02,
        style.appliance, (0.2, 0.2, 0.22, 1.0), max_angle=1.75,
    )
    # control panel right of the door, with the start button
    shell.box("panel", (0.045, 0.32, (z0 + z1) / 2), (0.045, 0.2, (z1 - z0) / 2), style.appliance)
    shell.box("light", (-0.17, 0.45, z1 - 0.03), (0.05, 0.02, 0.005), (1.0, 0.8, 0.2, 0.0), visual_only=True)
    fx.indicators["microwave"] = "microwave_shell_light"
    button = Part("microwave_button", density=300)
    button.joint = JointSpec(
        role="press", kind="slide", axis=(0, 1, 0), pos=(0, 0, 0), range=(0.0, 0.012),
        open_value=0.012, damping=0.5, stiffness=150.0,
    )
    button.box("cap", (0, -0.008, 0), (0.022, 0.008, 0.018), (0.3, 0.6, 0.3, 1.0))
    button.site("face", (0, -0.016, 0))
    fx.add(button, (0.045, 0.12, z0 + 0.15))
    fx.articulations.append(
        ArticulationSpec(button.name, button.joint, "microwave.control", f"{button.name}_face")
    )
    top = Part("microwave_counter")
    top.box("marker", (0.25, 0.3, COUNTER_HEIGHT + 0.0005), (0.14, 0.22, 0.0005), style.top, visual_only=True)
    _surface_region(top, "counter_microwave", 0.25, 0.28, 0.14, 0.22, COUNTER_HEIGHT)
    fx.add(top)
    # right of centre: the door swings open to the left, the arm reaches in from the right
    fx.station = (0.12, -STATION_STANDOFF, math.pi / 2)
    return fx


def cabinet(style: Style) -> Fixture:
    fx = Fixture("cabinet", width=0.8, depth=COUNTER_DEPTH)
    _base_cabinet(fx, style, solid_to=COUNTER_HEIGHT - TOP_THICKNESS)
    _hinged_box(
        fx, style, "cabinet", -0.38, 0.0, 0.12, 0.52, COUNTER_HEIGHT, COUNTER_HEIGHT + 0.42, 0.02,
        style.wood, style.wood, max_angle=1.75,
    )
    top = Part("cabinet_counter")
    top.box("marker", (0.24, 0.3, COUNTER_HEIGHT + 0.0005), (0.13, 0.22, 0.0005), style.top, visual_only=True)
    _surface_region(top, "counter_cabinet", 0.24, 0.28, 0.14, 0.22, COUNTER_HEIGHT)
    fx.add(top)
    fx.station = (0.12, -STATION_STANDOFF, math.pi / 2)  # as for the microwave
    return fx


def dining_table(style: Style) -> Fixture:
    fx = Fixture("dining_table", width=1.0, depth=0.7)
    p = Part("dining_table_body")
    h = 0.75
    p.box("top", (0, 0.35, h - 0.02), (0.5, 0.35, 0.02), style.wood)
    for i, (x, y) in enumerate(((-0.45, 0.05), (0.45, 0.05), (-0.45, 0.65), (0.45, 0.65))):
        p.box(f"leg{i}", (x, y, (h - 0.04) / 2), (0.025, 0.025, (h - 0.04) / 2), style.wood)
    _surface_region(p, "dining_table", 0, 0.3, 0.42, 0.25, h)
    fx.add(p)
    fx.station = (0.0, -STATION_STANDOFF + 0.02, math.pi / 2)
    return fx


def trash_can(style: Style) -> Fixture:
    fx = Fixture("trash_can", width=0.4, depth=0.4)
    p = Part("trash_can_body")
    h, r, t = 0.55, 0.18, 0.012
    colour = (0.25, 0.35, 0.3, 1.0)
    p.box("floor", (0, 0.2, t / 2), (r, r, t / 2), colour)
    p.box("wall_f", (0, 0.2 - r + t / 2, h / 2), (r, t / 2, h / 2), colour)
    p.box("wall_b", (0, 0.2 + r - t / 2, h / 2), (r, t / 2, h / 2), colour)
    p.box("wall_l", (-r + t / 2, 0.2, h / 2), (t / 2, r, h / 2), colour)
    p.box("wall_r", (r - t / 2, 0.2, h / 2), (t / 2, r, h / 2), colour)
    p.region("trash_can", (0, 0.2, h / 2 + 0.02), (r - t, r - t, h / 2))
    fx.add(p)
    fx.station = (0.0, -STATION_STANDOFF - 0.05, math.pi / 2)
    return fx


FIXTURE_BUILDERS = {
    "fridge": fridge,
    "drawer": drawer_unit,
    "sink": sink,
    "stove": stove,
    "microwave": microwave,
    "cabinet": cabinet,
    "dining_table": dining_table,
    "trash_can": trash_can,
}


def sample_style(rng: np.random.Generator) -> Style:
    """Colour randomisation: small hue/brightness changes around a plausible kitchen palette."""

    def jitter(c, amount=0.08):
        rgb = np.clip(np.array(c[:3]) + rng.uniform(-amount, amount, 3), 0.05, 0.98)
        return tuple(float(v) for v in rgb) + (1.0,)

    carcasses = [(0.82, 0.80, 0.76), (0.55, 0.62, 0.70), (0.45, 0.55, 0.45), (0.88, 0.86, 0.80)]
    tops = [(0.35, 0.33, 0.32), (0.75, 0.72, 0.68), (0.25, 0.25, 0.28)]
    return Style(
        carcass=jitter(carcasses[rng.integers(len(carcasses))] + (1,)),
        top=jitter(tops[rng.integers(len(tops))] + (1,), 0.04),
        wood=jitter((0.55, 0.38, 0.22, 1.0)),
    )
