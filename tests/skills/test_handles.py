"""Fixture parts the hand works (``skills/primitives/handles.py``): which part a joint moves, the
part's geoms, the hinge arcs the hand follows, and the grasp closed on a part.

The kitchen and executor are the module's (``conftest.py``); each test restores one start.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from uamcts.sim.kitchen import Placement
from uamcts.domain.outcome import Violation
from uamcts.skills.motion import MotionFailure
from uamcts.skills.primitives import doors
from uamcts.skills.primitives.handles import close_on_part, hinge_arc, part_geoms, part_of

START = Placement("fridge", {"apple": "dining_table"})
HINGED = ["fridge.joint", "microwave.joint", "cabinet.joint", "faucet.control",
          "burner_left.control", "burner_right.control"]
PARTS = {"fridge.joint": "fridge_door", "microwave.joint": "microwave_door",
         "cabinet.joint": "cabinet_door", "drawer.joint": "drawer_tray",
         "faucet.control": "faucet_lever", "burner_left.control": "knob_left",
         "burner_right.control": "knob_right", "microwave.control": "microwave_button"}


@pytest.fixture(scope="module")
def start_snapshot(kitchen):
    kitchen.reset(START, seed=0)
    return kitchen.snapshot()


@pytest.fixture
def k(kitchen, start_snapshot):
    kitchen.restore(start_snapshot)
    kitchen.servo.gripper_closed = False
    yield kitchen
    kitchen.restore(start_snapshot)


def _set_joint(k, feature, q):
    j = k.km.joints[feature]
    k.data.qpos[j.qpos] = q
    k.data.qvel[j.dof] = 0.0
    mujoco.mj_forward(k.model, k.data)


# -- part_of, part_geoms ------------------------------------------------------------------------

def test_every_fixture_joint_names_its_part_and_the_part_has_a_root_body(k):
    assert set(k.km.joints) == set(PARTS)
    for feature, part in PARTS.items():
        assert part_of(feature) == part
        assert k.model.body(f"{part}_root").id > 0


def test_an_unknown_feature_is_a_key_error():
    with pytest.raises(KeyError):
        part_of("oven.joint")


def test_part_geoms_are_exactly_the_root_bodys_geoms(k, ex):
    m = k.model
    seen: set[int] = set()
    for part in PARTS.values():
        body = m.body(f"{part}_root").id
        geoms = part_geoms(ex.motion, part)
        assert geoms, part
        assert all(m.geom_bodyid[g] == body for g in geoms)
        assert len(geoms) == int(np.sum(m.geom_bodyid == body))
        assert not geoms & seen  # no geom belongs to two parts
        seen |= geoms


# -- hinge_arc ------------------------------------------------------------------------------------

def _axis_frame(k, feature):
    j = k.km.joints[feature]
    pivot = k.data.xanchor[j.joint].copy()
    axis = k.data.xaxis[j.joint] / np.linalg.norm(k.data.xaxis[j.joint])
    return pivot, axis


def _radial(p, pivot, axis):
    v = p - pivot
    return v - (v @ axis) * axis


@pytest.mark.parametrize("feature", HINGED)
def test_a_hinge_arc_keeps_the_handle_on_its_circle_about_the_axis(k, ex, feature):
    j = k.km.joints[feature]
    target = 0.9 * j.open_value
    pivot, axis = _axis_frame(k, feature)
    handle = k.data.site_xpos[j.handle_site].copy()
    q0 = float(k.data.qpos[j.qpos])  # closed, give or take what settling left
    R0 = np.eye(3)
    arc = hinge_arc(ex.motion, feature, target, j.handle_site, R0)
    assert len(arc) == max(2, int(abs(target - q0) / 0.08))
    r0 = _radial(handle, pivot, axis)
    h0 = (handle - pivot) @ axis
    prev = r0
    for i, (p, R) in enumerate(arc, start=1):
        r = _radial(p, pivot, axis)
        assert np.linalg.norm(r) == pytest.approx(np.linalg.norm(r0), abs=1e-9)  # same radius
        assert (p - pivot) @ axis == pytest.approx(h0, abs=1e-9)  # same height along the axis
        ang = (target - q0) * i / len(arc)
        if np.linalg.norm(r0) > 1e-6:
            # the signed angle turned so far about the axis is i / n of the whole turn
            assert np.arctan2(np.cross(r0, r) @ axis, r0 @ r) == pytest.approx(ang, abs=1e-9)
            assert np.linalg.norm(r - prev) > 0  # every waypoint moves on
        else:  # a knob's grip point is on its axis: the hand turns on the spot
            assert p == pytest.approx(handle, abs=1e-9)
        prev = r
        # the hand turns with the part: R = Rq @ R0, a rotation by the same angle
        assert R @ R.T == pytest.approx(np.eye(3), abs=1e-9)
        assert R @ axis == pytest.approx(axis, abs=1e-9)
        assert (np.trace(R) - 1) / 2 == pytest.approx(np.cos(ang), abs=1e-9)


@pytest.mark.parametrize("feature", ["fridge.joint", "cabinet.joint", "faucet.control", "burner_left.control"])
def test_a_hinge_arc_ends_where_the_handle_is_at_the_target_angle(k, ex, feature):
    j = k.km.joints[feature]
    target = 0.8 * j.open_value
    end, _ = hinge_arc(ex.motion, feature, target, j.handle_site, np.eye(3))[-1]
    _set_joint(k, feature, target)
    assert k.data.site_xpos[j.handle_site] == pytest.approx(end, abs=1e-6)


def test_a_hinge_arc_starts_from_the_current_angle_and_runs_back_to_closed(k, ex):
    feature = "fridge.joint"
    j = k.km.joints[feature]
    closed_handle = k.data.site_xpos[j.handle_site].copy()
    q0 = 0.7 * j.open_value
    _set_joint(k, feature, q0)
    R0 = np.eye(3)
    arc = hinge_arc(ex.motion, feature, 0.0, j.handle_site, R0)
    assert len(arc) == max(2, int(q0 / 0.08))
    assert arc[-1][0] == pytest.approx(closed_handle, abs=1e-6)
    # closing turns the hand back: the last orientation undoes the door's angle
    pivot, axis = _axis_frame(k, feature)
    R_last = arc[-1][1]
    assert (np.trace(R_last) - 1) / 2 == pytest.approx(np.cos(q0), abs=1e-9)
    r_open = _radial(k.data.site_xpos[j.handle_site], pivot, axis)
    r_closed = _radial(closed_handle, pivot, axis)
    assert np.arctan2(np.cross(r_open, r_closed) @ axis, r_open @ r_closed) == pytest.approx(-q0, abs=1e-6)


def test_a_short_hinge_arc_still_has_two_waypoints_and_carries_the_hand_orientation(k, ex):
    j = k.km.joints["burner_right.control"]
    q0 = float(k.data.qpos[j.qpos])
    R0 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    arc = hinge_arc(ex.motion, "burner_right.control", 0.05, j.handle_site, R0)
    assert len(arc) == 2
    pivot, axis = _axis_frame(k, "burner_right.control")
    from uamcts.skills.primitives.hand import axis_rotation

    for i, (_, R) in enumerate(arc, start=1):
        assert R == pytest.approx(axis_rotation(axis, (0.05 - q0) * i / 2) @ R0, abs=1e-12)


# -- close_on_part ------------------------------------------------------------------------------

def test_closing_on_a_part_out_of_reach_fails_unreachable_and_opens_again(k, ex):
    eq = k.km.grasp_welds["fridge_door"]
    assert k.data.eq_active[eq] == 0
    fail = close_on_part(ex.motion, "fridge_door")
    assert isinstance(fail, MotionFailure)
    assert fail.violation is Violation.UNREACHABLE
    assert "fridge door" in fail.detail
    assert k.servo.gripper_closed is False  # it lets go again
    assert k.data.eq_active[eq] == 0  # and nothing was welded


def test_closing_on_the_fridge_handle_welds_the_door_to_the_hand(k, ex, monkeypatch):
    """Through the open primitive, which brings the hand to the handle: the close succeeds with
    the gripper closed, both pads on the door, and the door's grasp weld switched on."""
    from uamcts.skills import grasp as g

    seen = []

    def spy(ctx, part):
        fail = close_on_part(ctx, part)
        body = k.model.body(f"{part}_root").id
        seen.append((part, fail, k.servo.gripper_closed, g.both_pads_touch(k, body),
                     int(k.data.eq_active[k.km.grasp_welds[part]])))
        return fail

    monkeypatch.setattr(doors, "close_on_part", spy)
    out = ex.execute("open(fridge)")
    assert out.success, out.detail
    assert seen and seen[0] == ("fridge_door", None, True, True, 1)
