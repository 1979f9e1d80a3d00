"""Movable kitchen objects: one free-jointed :class:`Part` each, sized for the Panda gripper.

Every object has a ``grasp`` site (where the fingers close; for the knife and the pan, on the
handle) and a ``bottom_offset`` (centre height above the support when it stands upright). The
mug carries a visual-only "dirt" geom whose alpha shows clean(mug) in the rendered frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from uamcts.sim.parts import Part
from uamcts.domain.vocabulary import OBJECTS


@dataclass(frozen=True)
class ObjectGeometry:
    footprint_radius: float  # for placement: objects keep this far apart and from region edges
    bottom_offset: float  # body origin above the support plane
    height: float


def _mug(rgba) -> Part:
    # Collision is one solid cylinder plus the handle: nothing is ever put inside the mug, and a
    # ring of wall boxes costs ~40 contacts at rest. The rim and the dirt are visual.
    p = Part("mug", density=250)
    r, h = 0.031, 0.045  # 6.2 cm across: 9 mm to spare each side in the 8 cm Panda grip
    p.cylinder("body", (0, 0, 0), r, h, rgba)
    p.cylinder("inside", (0, 0, h - 0.004), r - 0.006, 0.0045, (0.12, 0.12, 0.12, 1), visual_only=True)
    p.box("handle", (r + 0.012, 0, 0), (0.012, 0.006, 0.025), rgba)
    p.cylinder("dirt", (0, 0, 0.0), r + 0.001, h * 0.8, (0.35, 0.22, 0.08, 1.0), visual_only=True)
    p.site("grasp", (0, 0, 0.01))
    p.free = True
    return p


def build_object_part(name: str, rng: np.random.Generator) -> tuple[Part, ObjectGeometry]:
    """The Part of one vocabulary object, with slight colour randomisation."""

    def col(base, amount=0.06):
        rgb = np.clip(np.array(base) + rng.uniform(-amount, amount, 3), 0.02, 0.98)
        return tuple(float(v) for v in rgb) + (1.0,)

    if name == "mug":
        p = _mug(col((0.85, 0.85, 0.88)))
        _resist_creep(p)
        return p, ObjectGeometry(0.05, 0.045, 0.09)
    p = Part(name, density=500)
    if name == "bread":
        p.box("loaf", (0, 0, 0), (0.09, 0.031, 0.035), col((0.78, 0.55, 0.28)))
        p.box("cut", (-0.091, 0, 0), (0.001, 0.03, 0.03), (0.95, 0.88, 0.7, 0.0), visual_only=True)
        geo = ObjectGeometry(0.1, 0.035, 0.07)
    elif name == "bread_slice":
        p.box("slice", (0, 0, 0), (0.03, 0.031, 0.033), col((0.93, 0.82, 0.6)))
        geo = ObjectGeometry(0.05, 0.033, 0.066)
    elif name == "knife":
        p.box("handle", (-0.045, 0, 0), (0.045, 0.012, 0.012), col((0.15, 0.1, 0.08)))
        p.box("blade", (0.055, 0, -0.002), (0.055, 0.002, 0.01), (0.8, 0.8, 0.82, 1.0))
        p.site("grasp", (-0.045, 0, 0))
        p.density = 700
        geo = ObjectGeometry(0.08, 0.012, 0.024)  # long but thin: a smaller keep-out than its length
    elif name == "apple":
        p.sphere("fruit", (0, 0, 0), 0.032, col((0.75, 0.1, 0.08)))
        p.cylinder("stem", (0, 0, 0.036), 0.003, 0.006, (0.3, 0.2, 0.1, 1.0), visual_only=True)
        geo = ObjectGeometry(0.045, 0.034, 0.068)
    elif name == "pan":
        # solid for collision (one cylinder), hollow to the eye
        p.cylinder("dish", (0, 0, 0.0), 0.075, 0.02, col((0.2, 0.2, 0.22)))
        p.cylinder("inside", (0, 0, 0.0205), 0.068, 0.0005, (0.35, 0.35, 0.37, 1.0), visual_only=True)
        p.box("handle", (0.13, 0, 0.0), (0.055, 0.012, 0.01), col((0.1, 0.08, 0.06)))
        p.site("grasp", (0.145, 0, 0))
        p.density = 400
        geo = ObjectGeometry(0.13, 0.02, 0.04)
    elif name == "bowl":
        p.cylinder("body", (0, 0, 0.0), 0.032, 0.028, col((0.3, 0.5, 0.8)))
        p.cylinder("inside", (0, 0, 0.0285), 0.027, 0.0005, (0.9, 0.9, 0.9, 1.0), visual_only=True)
        geo = ObjectGeometry(0.05, 0.028, 0.056)
    elif name == "cup":
        p.cylinder("body", (0, 0, 0), 0.029, 0.045, col((0.2, 0.7, 0.4)))
        geo = ObjectGeometry(0.045, 0.045, 0.09)
    elif name == "tomato":
        p.sphere("fruit", (0, 0, 0), 0.03, col((0.9, 0.2, 0.1)))
        p.box("cut", (0, 0, 0), (0.031, 0.001, 0.028), (0.95, 0.5, 0.4, 0.0), visual_only=True)
        geo = ObjectGeometry(0.04, 0.03, 0.06)
    elif name == "tomato_slice":
        p.cylinder("slice", (0, 0, 0), 0.03, 0.012, col((0.95, 0.35, 0.25)))
        geo = ObjectGeometry(0.04, 0.012, 0.024)
    elif name == "sponge":
        p.box("foam", (0, 0, 0), (0.045, 0.03, 0.018), col((0.95, 0.85, 0.2)))
        p.density = 150
        geo = ObjectGeometry(0.06, 0.018, 0.036)
    else:  # pragma: no cover - the vocabulary and this table are kept in step by a test
        raise KeyError(name)
    if not any(s["name"] == "grasp" for s in p.sites):
        p.site("grasp", (0, 0, 0))
    p.free = True
    _resist_creep(p)
    return p, geo


OBJECT_NAMES = tuple(o.name for o in OBJECTS)

# Torsional friction on objects (condim 4), a 2 cm contact patch's worth. Without it MuJoCo's
# soft frictional contacts let a resting object creep about the vertical: measured over 20 s at
# rest, the pan in the cabinet turned 13.7 degrees (its handle's end 3 cm sideways, until the
# hand coming for it met the cabinet's side: T5 seed 5), a bowl 23 and a mug 10; with it 2.5,
# 1.0 and 0.2.
TORSIONAL_FRICTION = 0.02  # metres


def _resist_creep(p: Part) -> None:
    p.condim = 4
    p.friction = (p.friction[0], TORSIONAL_FRICTION, p.friction[2])


def footprint_circles(model, geoms, rotation: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """An object's footprint seen from above, with the object turned by ``rotation`` (world
    from body, 3x3): circles (xy offset from its body origin, radius) covering its collision
    ``geoms``. A box is a row of circles along its longer side (a pan's handle is a thin bar,
    not a disc as long as the pan). Used where the kitchen sets an object down at the start and
    where a skill sets a held one down."""
    out = []
    for gid in np.asarray(geoms).tolist():
        centre = (rotation @ model.geom_pos[gid])[:2]
        size = model.geom_size[gid]
        if model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX:
            local = np.zeros(9)
            mujoco.mju_quat2Mat(local, model.geom_quat[gid])
            Rg = rotation @ local.reshape(3, 3)
            # the two axes closest to horizontal, the longer one first
            axes = sorted(((Rg[:, i], float(size[i])) for i in range(3)), key=lambda t: abs(t[0][2]))[:2]
            (u, a), (_, b) = sorted(axes, key=lambda t: -t[1])
            n = int(math.ceil((a - b) / max(b, 1e-3))) + 1
            u2 = u[:2] / (np.linalg.norm(u[:2]) + 1e-9)
            for t in np.linspace(-(a - b), a - b, n):
                out.append((centre + t * u2, b * math.sqrt(2.0)))
        elif model.geom_type[gid] in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_SPHERE):
            out.append((centre, float(size[0])))
        else:
            out.append((centre, float(model.geom_rbound[gid])))
    return out
