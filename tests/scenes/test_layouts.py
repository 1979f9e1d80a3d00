"""The layouts' base paths: from a station the base turns while it travels along the aisle, and
the footprint it sweeps keeps clear of every fixture."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uamcts.scenes.geometry import Pose2D, wrap_angle
from uamcts.scenes.layouts import BASE_FOOTPRINT, LAYOUT_NAMES, _rect_overlap, resolve_layout

CLEARANCE = 0.08  # metres every swept footprint keeps from every fixture (12 cm measured)


def _padded_footprint(pose: Pose2D, pad: float) -> np.ndarray:
    (x0, x1), (y0, y1) = BASE_FOOTPRINT
    local = [(x0 - pad, y0 - pad), (x1 + pad, y0 - pad), (x1 + pad, y1 + pad), (x0 - pad, y1 + pad)]
    return np.array([pose.apply((x, y, 0))[:2] for x, y in local])


def _swept(pts: list[Pose2D], step: float = 0.05, turn: float = 0.05):
    for p, q in zip(pts[:-1], pts[1:]):
        dyaw = wrap_angle(q.yaw - p.yaw)
        n = max(2, math.ceil(math.hypot(q.x - p.x, q.y - p.y) / step), math.ceil(abs(dyaw) / turn))
        for t in np.linspace(0, 1, n + 1):
            yield Pose2D(p.x + t * (q.x - p.x), p.y + t * (q.y - p.y), p.yaw + t * dyaw)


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
            for pose in _swept([layout.station(s)] + layout.path(s, g)):
                fp = _padded_footprint(pose, CLEARANCE)
                hit = [i for i, f in enumerate(fixtures) if _rect_overlap(fp, f)]
                assert not hit, (name, s, g, pose)
