"""The layouts' base paths: from a station the base turns while it travels along the aisle, and
the footprint it sweeps keeps clear of every fixture."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uamcts.sim.geometry import Pose2D, wrap_angle
from uamcts.sim.layouts import LAYOUT_NAMES, _rect_overlap, base_footprint, path_poses, resolve_layout

CLEARANCE = 0.08  # metres every swept footprint keeps from every fixture (12 cm measured)


def _same(poses: list[Pose2D], expected: list[Pose2D]) -> None:
    assert len(poses) == len(expected)
    for p, e in zip(poses, expected):
        assert np.allclose(p.as_array(), e.as_array()), (p, e)


def test_from_a_station_the_base_turns_on_the_way_without_stopping():
    layout = resolve_layout("galley")
    pts = layout.path("sink", "dining_table")
    # aisle point of the start, the goal's aisle point (turned on the way), the goal's station
    _same(pts, [layout.aisle("sink"), layout.aisle("dining_table"), layout.station("dining_table")])
    assert abs(wrap_angle(pts[1].yaw - pts[0].yaw)) > 3.0  # the half turn happens while travelling


def test_from_no_station_the_base_turns_in_place_first():
    layout = resolve_layout("galley")
    here = Pose2D(0.3, -1.2, 0.4)
    a = layout.aisle("stove")
    pts = layout.path(None, "stove", start_pose=here)
    _same(pts, [here, Pose2D(here.x, here.y, a.yaw), a, layout.station("stove")])


@pytest.mark.parametrize("name", LAYOUT_NAMES)
def test_every_path_sweeps_clear_of_every_fixture(name):
    layout = resolve_layout(name)
    fixtures = [f.footprint() for f in layout.fixtures.values()]
    for s in layout.fixtures:
        for g in layout.fixtures:
            if s == g:
                continue
            # twice as fine as the check when a layout is resolved, from the station itself
            pts = [layout.station(s)] + layout.path(s, g)
            poses = list(path_poses(pts, step=0.05, turn=0.05, min_per_segment=2))
            assert len(poses) > sum(math.hypot(q.x - p.x, q.y - p.y) for p, q in zip(pts, pts[1:])) / 0.05
            for pose in poses:
                fp = base_footprint(pose, pad=CLEARANCE)
                hit = [i for i, f in enumerate(fixtures) if _rect_overlap(fp, f)]
                assert not hit, (name, s, g, pose)


def test_a_fixture_moved_into_the_aisle_is_refused():
    from uamcts.errors import SceneError
    from uamcts.sim.layouts import _validate

    layout = resolve_layout("galley")
    table = layout.fixtures["dining_table"]
    table.frame = Pose2D(table.frame.x, -1.2, table.frame.yaw)  # from 2.3 m to 1.2 m off the wall
    with pytest.raises(SceneError, match="hits dining_table"):
        _validate(layout)
