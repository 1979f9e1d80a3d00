"""The robot's cameras: RGB-D of both views, the camera model, randomisation that never touches
the simulation, and segmentation labels."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import ConfigError
from uamcts.sim.cameras import (MAX_DEPTH, Randomisation, RobotCameras, camera_model)
from uamcts.sim.kitchen import Kitchen, KitchenConfig
from uamcts.domain.tasks import get_task


@pytest.fixture(scope="module")
def kitchen():
    k = Kitchen(KitchenConfig())
    k.reset_task(get_task("T1"), 0)
    return k


@pytest.fixture(scope="module")
def cams(kitchen):
    c = RobotCameras(kitchen, 48)
    yield c
    c.close()


def test_both_views_are_rgb_and_metric_depth(cams):
    f = cams.capture()
    for v in ("head", "wrist"):
        assert f.rgb[v].shape == (48, 48, 3) and f.rgb[v].dtype == np.uint8
        assert f.depth[v].shape == (48, 48) and f.depth[v].dtype == np.float32
        assert 0.0 < f.depth[v].min() and f.depth[v].max() <= MAX_DEPTH
        assert f.rgb[v].std() > 5  # a scene, not a blank frame
    assert f.segmentation is None
    # the wrist camera looks at what is just in front of the hand; the head across the station
    assert np.median(f.depth["wrist"]) < np.median(f.depth["head"]) + 1.0


def test_a_capture_is_deterministic_and_the_randomised_one_differs(cams):
    a, b = cams.capture(), cams.capture()
    assert np.array_equal(a.rgb["head"], b.rgb["head"])
    r = cams.capture(rng=np.random.default_rng(0), randomisation=Randomisation.training())
    assert not np.array_equal(a.rgb["head"], r.rgb["head"])
    r2 = cams.capture(rng=np.random.default_rng(0), randomisation=Randomisation.training())
    assert np.array_equal(r.rgb["head"], r2.rgb["head"])  # seeded


def test_randomisation_and_the_camera_model_leave_the_simulation_alone(kitchen, cams):
    qpos, rgba = kitchen.data.qpos.copy(), kitchen.model.geom_rgba.copy()
    cams.capture(rng=np.random.default_rng(1), randomisation=Randomisation.training(),
                 segmentation=True)
    assert np.array_equal(kitchen.data.qpos, qpos)
    assert np.array_equal(kitchen.model.geom_rgba, rgba)


def test_the_camera_model_draws_the_robot_as_its_hulls(kitchen):
    m, kept = camera_model(kitchen.model, kitchen.km.robot.robot_bodies)
    hidden = (m.geom_rgba[:, 3] == 0) & (kitchen.model.geom_rgba[:, 3] > 0)
    assert hidden.sum() >= 10  # the detailed arm and base meshes
    assert np.isin(m.geom_bodyid[hidden], kitchen.km.robot.robot_bodies).all()
    assert not kept[hidden].any()
    # nothing but the robot changed
    assert np.array_equal(m.geom_rgba[kept], kitchen.model.geom_rgba[kept])


def test_the_live_models_colours_reach_the_cameras(kitchen, cams):
    g = kitchen.km.indicators["mug_dirt"]
    before = kitchen.model.geom_rgba[g].copy()
    try:
        kitchen.model.geom_rgba[g, :3] = (0.1, 0.9, 0.1)
        cams.capture(("wrist",))
        assert np.allclose(cams._model.geom_rgba[g], kitchen.model.geom_rgba[g])
    finally:
        kitchen.model.geom_rgba[g] = before


def test_segmentation_names_geoms_and_the_survey_moves_the_head(kitchen, cams):
    f = cams.capture(segmentation=True)
    for v in ("head", "wrist"):
        seg = f.segmentation[v]
        assert seg.shape == (48, 48)
        assert seg.min() >= -1 and seg.max() < kitchen.model.ngeom
        assert (seg >= 0).mean() > 0.5
    pose = kitchen.layout.station("fridge")
    s = cams.capture(("head",), head_pose=pose)
    assert set(s.rgb) == {"head"}
    assert not np.array_equal(s.rgb["head"], f.rgb["head"])


def test_a_size_out_of_range_is_refused(kitchen):
    with pytest.raises(ConfigError, match="between 16 and 512"):
        RobotCameras(kitchen, 8)
