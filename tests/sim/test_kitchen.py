"""The physics kitchen: every layout compiles, every predicate is made true and false by physics,
seeds are deterministic. One Kitchen per module keeps this fast (a reset is ~0.4 s)."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import SceneError, UnknownNameError
from uamcts.sim.kitchen import Kitchen, KitchenConfig, Placement
from uamcts.sim.kitchen_model import build_kitchen_model
from uamcts.sim.layouts import LAYOUT_NAMES
from uamcts.sim.predicates import object_location, read_facts, read_state
from uamcts.domain.state import NUM_FEATURES
from uamcts.domain.vocabulary import FACT_INDEX, OPENABLES, Fact

BASIC = Placement(
    "dining_table",
    {
        "mug": "cabinet",
        "bread": "counter_sink",
        "knife": "drawer",
        "apple": "fridge",
        "pan": "counter_cabinet",
        "bowl": "counter_drawer",
        "cup": "dining_table",
        "tomato": "counter_fridge",
        "sponge": "counter_microwave",
    },
)


def holds(kitchen, pred, *args) -> bool:
    return bool(read_facts(kitchen)[FACT_INDEX[Fact(pred, tuple(args)).key]])


@pytest.fixture(scope="module")
def kitchen_and_start():
    k = Kitchen(KitchenConfig())
    k.reset(BASIC, seed=0)
    return k, k.snapshot()


@pytest.fixture(scope="module")
def kitchen(kitchen_and_start):
    return kitchen_and_start[0]


@pytest.fixture
def fresh(kitchen_and_start):
    """The module kitchen at its start (BASIC, seed 0) for each test, whatever the tests before
    it did: it used to snapshot the kitchen as the last test left it, so a test that ran after
    one resetting the kitchen to another placement saw that placement (they passed in file
    order only)."""
    kitchen, start = kitchen_and_start
    kitchen.restore(start)
    yield kitchen
    kitchen.restore(start)


@pytest.mark.parametrize("layout", LAYOUT_NAMES)
def test_every_layout_compiles_and_places(layout):
    km = build_kitchen_model(layout)
    assert km.model.nbody > 40
    k = Kitchen(KitchenConfig(layout=layout))
    k.reset(BASIC, seed=3)
    state = read_state(k)
    for obj, rec in BASIC.locations.items():
        pred = "in" if rec in ("cabinet", "drawer", "fridge", "sink_basin", "microwave", "trash_can") else "on"
        assert state.holds(pred, obj, rec), (layout, obj, rec, state.true_facts())
    assert state.holds("at", "dining_table")


def test_unknown_names_list_valid_choices():
    with pytest.raises(UnknownNameError, match="galley"):
        build_kitchen_model("mansion")
    with pytest.raises(UnknownNameError, match="Panda"):
        build_kitchen_model("galley", "R2D2")


def test_initial_state_matches_placement(fresh):
    facts = read_state(fresh).true_facts()
    assert "in(mug,cabinet)" in facts and "in(knife,drawer)" in facts
    assert "on(cup,dining_table)" in facts
    assert not any(f.startswith("open(") for f in facts)  # everything starts closed
    assert not any("slice" in f for f in facts)  # slices do not exist yet


@pytest.mark.parametrize("openable", [r.name for r in OPENABLES])
def test_open_closed_read_from_joint(fresh, openable):
    j = fresh.km.joints[f"{openable}.joint"]
    fresh.data.qpos[j.qpos] = 0.8 * j.open_value
    fresh.step(1)
    assert holds(fresh, "open", openable)
    fresh.data.qpos[j.qpos] = 0.05 * j.open_value
    fresh.step(1)
    assert not holds(fresh, "open", openable)


@pytest.mark.parametrize("appliance", ["faucet", "burner_left", "burner_right"])
def test_controls_turn_appliances_on_and_off(fresh, appliance):
    j = fresh.km.joints[f"{appliance}.control"]
    fresh.data.qpos[j.qpos] = j.open_value
    fresh.step(1)
    assert holds(fresh, "is_on", appliance)
    fresh.data.qpos[j.qpos] = 0.0
    fresh.step(1)
    assert not holds(fresh, "is_on", appliance)


def _press_button(k):
    j = k.km.joints["microwave.control"]
    for _ in range(12):  # a finger holds the button in for a moment...
        k.data.qpos[j.qpos] = j.open_value
        k.data.qvel[j.dof] = 0
        k.step(1)
    k.data.qpos[j.qpos] = 0.0
    k.step(10)  # ...and lets go


def test_microwave_button_latches_only_with_door_closed(fresh):
    _press_button(fresh)
    assert holds(fresh, "is_on", "microwave")
    door = fresh.km.joints["microwave.joint"]
    fresh.data.qpos[door.qpos] = 0.8 * door.open_value
    fresh.step(10)
    assert not holds(fresh, "is_on", "microwave")  # opening the door stops it
    _press_button(fresh)
    assert not holds(fresh, "is_on", "microwave")  # and it will not start while open


def test_at_station_from_base_pose(fresh):
    assert holds(fresh, "at", "dining_table")
    fresh.set_base_pose(fresh.layout.station("sink"))
    fresh.servo.hold_current()
    fresh.step(1)
    assert holds(fresh, "at", "sink") and not holds(fresh, "at", "dining_table")
    aisle = fresh.layout.aisle("sink")
    fresh.set_base_pose(aisle)
    fresh.servo.hold_current()
    fresh.step(1)
    assert not any(holds(fresh, "at", s) for s in ("sink", "dining_table"))


def test_a_robot_station_offset_moves_every_station_back_and_to_the_right():
    """Another arm works from its own spot before each fixture: ``station_offset`` (back, right)
    is measured in the station's own frame, and the robot starts and is 'at' the moved spot."""
    from uamcts.errors import ConfigError
    from uamcts.sim.layouts import resolve_layout
    from uamcts.sim.robots import robot_spec

    nominal, moved = resolve_layout("galley"), resolve_layout("galley", station_offset=(0.08, 0.12))
    for name in nominal.fixtures:
        a, b = nominal.station(name), moved.station(name)
        forward = np.array([np.cos(a.yaw), np.sin(a.yaw)])
        left = np.array([-forward[1], forward[0]])
        d = np.array([b.x - a.x, b.y - a.y])
        assert b.yaw == a.yaw
        assert d @ forward == pytest.approx(-0.08) and d @ left == pytest.approx(-0.12), name
        assert np.allclose(moved.aisle(name).as_array(), nominal.aisle(name).as_array())
    for bad in ((-0.1, 0.0), (0.6, 0.0), (0.0, 0.3)):
        with pytest.raises(ConfigError, match="station_offset"):
            resolve_layout("galley", station_offset=bad)
    # one station's own offset, over the rest's
    both = resolve_layout("galley", station_offset=(0.08, 0.12), station_offsets={"drawer": (0.12, 0.0)})
    a, b = nominal.station("drawer"), both.station("drawer")
    assert b.yaw == a.yaw and np.array([b.x - a.x, b.y - a.y]) @ np.array([np.cos(a.yaw), np.sin(a.yaw)]) \
        == pytest.approx(-0.12)
    for name in set(nominal.fixtures) - {"drawer"}:
        assert np.allclose(both.station(name).as_array(), moved.station(name).as_array()), name
    with pytest.raises(ConfigError, match="station_offsets\\['drawer'\\]"):
        resolve_layout("galley", station_offsets={"drawer": (-0.1, 0.0)})
    with pytest.raises(ConfigError, match="station"):
        resolve_layout("galley", station_offsets={"garage": (0.1, 0.0)})
    assert robot_spec("Sawyer").station_offset != (0.0, 0.0)
    k = Kitchen(KitchenConfig(robot="Sawyer"))
    k.reset(BASIC, seed=0)
    assert holds(k, "at", "dining_table")
    pose, station = k.base_pose(), k.layout.station("dining_table")
    assert abs(pose.x - station.x) < 0.01 and abs(pose.y - station.y) < 0.01


def test_in_and_on_follow_the_object(fresh):
    assert holds(fresh, "on", "bread", "counter_sink")
    centre, _, half = fresh.region_frame("sink_basin")
    fresh._set_object_pose("bread", centre - np.array([0, 0, half[2] - 0.04]), 0.0)
    fresh.step(100)
    assert holds(fresh, "in", "bread", "sink_basin")
    assert not holds(fresh, "on", "bread", "counter_sink")


def test_on_needs_support_not_hovering(fresh):
    centre, _, half = fresh.region_frame("counter_drawer")
    bowl = fresh.km.objects["bowl"]
    fresh._set_object_pose("bowl", centre + np.array([0.0, 0.0, 0.05]), 0.0)  # mid-air
    fresh.model.body_gravcomp[bowl.body] = 1.0  # keep it floating for the check
    fresh.step(1)
    assert not holds(fresh, "on", "bowl", "counter_drawer")
    fresh.model.body_gravcomp[bowl.body] = 0.0
    fresh.step(250)
    assert holds(fresh, "on", "bowl", "counter_drawer")


def test_drawer_region_moves_with_the_drawer(fresh):
    assert holds(fresh, "in", "knife", "drawer")
    before = fresh.object_position("knife")
    j = fresh.km.joints["drawer.joint"]
    for q in np.linspace(0, j.open_value, 400):  # pulled out over 0.8 s: friction carries the knife
        fresh.data.qpos[j.qpos] = q
        fresh.data.qvel[j.dof] = j.open_value / 0.8
        fresh.step(1)
    fresh.data.qvel[j.dof] = 0
    fresh.step(50)
    assert holds(fresh, "open", "drawer")
    assert holds(fresh, "in", "knife", "drawer")
    assert np.linalg.norm(fresh.object_position("knife") - before) > 0.2


def test_holding_from_assisted_grasp(fresh):
    assert not holds(fresh, "holding", "apple")
    weld = fresh.km.grasp_welds["apple"]
    fresh.grasped = "apple"
    # the hand's belief alone, no weld and no finger on it (a friction grasp that lost it): no
    assert not holds(fresh, "holding", "apple")
    fresh.data.eq_active[weld] = 1
    assert holds(fresh, "holding", "apple")
    assert not holds(fresh, "in", "apple", "fridge")  # a held object is nowhere else
    fresh.data.eq_active[weld] = 0
    fresh.grasped = None
    assert not holds(fresh, "holding", "apple")


def test_faucet_cleans_what_is_in_the_basin(fresh):
    assert not holds(fresh, "clean", "mug")
    centre, _, half = fresh.region_frame("sink_basin")
    fresh._set_object_pose("mug", centre - np.array([0, 0, half[2] - 0.05]), 0.0)
    fresh.step(50)
    assert holds(fresh, "in", "mug", "sink_basin") and not holds(fresh, "clean", "mug")
    j = fresh.km.joints["faucet.control"]
    fresh.data.qpos[j.qpos] = j.open_value
    fresh.step(20)
    assert holds(fresh, "clean", "mug")
    # the dirt is visible in the rendered model until the mug is clean
    assert fresh.model.geom_rgba[fresh.km.indicators["mug_dirt"], 3] == 0.0


def test_microwave_heats_and_fridge_cools(fresh):
    centre, _, half = fresh.region_frame("microwave")
    fresh._set_object_pose("apple", centre - np.array([0, 0, half[2] - 0.04]), 0.0)
    fresh.step(50)
    assert holds(fresh, "in", "apple", "microwave")
    _press_button(fresh)
    assert holds(fresh, "hot", "apple") and not holds(fresh, "cold", "apple")
    centre, _, half = fresh.region_frame("fridge")
    fresh._set_object_pose("apple", centre - np.array([0, 0, half[2] - 0.04]), 0.0)
    fresh.step(50)
    assert holds(fresh, "cold", "apple") and not holds(fresh, "hot", "apple")


def test_slice_brings_the_premade_slice(fresh):
    assert not holds(fresh, "sliced", "bread")
    assert object_location(fresh, "bread_slice") is None
    assert fresh.slice("bread")
    fresh.step(100)
    assert holds(fresh, "sliced", "bread")
    assert holds(fresh, "on", "bread_slice", "counter_sink")
    assert not fresh.slice("bread")  # only once


def _parked_contacts(kitchen, obj: str) -> int:
    body = kitchen.km.objects[obj].body
    d, m = kitchen.data, kitchen.model
    return sum(1 for c in d.contact[: d.ncon] if body in (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]))


def test_a_parked_object_floats_still_without_contacts_until_it_is_cut_free(fresh):
    """Parked objects are held above the floor by a weld (floor contacts cost every step); the
    cut slice comes out of its weld and rests on the counter."""
    parked = fresh.object_position("bread_slice").copy()
    fresh.step(500)
    np.testing.assert_allclose(fresh.object_position("bread_slice"), parked, atol=2e-3)
    assert _parked_contacts(fresh, "bread_slice") == 0
    assert fresh.data.eq_active[fresh.km.park_welds["bread_slice"]] == 1
    assert fresh.slice("bread")
    assert fresh.data.eq_active[fresh.km.park_welds["bread_slice"]] == 0
    fresh.step(200)
    assert holds(fresh, "on", "bread_slice", "counter_sink")
    assert _parked_contacts(fresh, "bread_slice") > 0  # resting, not held
    snap_free = fresh.snapshot()
    fresh.reset(BASIC, seed=0)  # parked again for the next episode
    assert fresh.data.eq_active[fresh.km.park_welds["bread_slice"]] == 1
    fresh.restore(snap_free)
    assert fresh.data.eq_active[fresh.km.park_welds["bread_slice"]] == 0


def test_same_seed_same_state_different_seed_differs():
    a, b, c = Kitchen(), Kitchen(), Kitchen()
    a.reset(BASIC, seed=7)
    b.reset(BASIC, seed=7)
    c.reset(BASIC, seed=8)
    sa, sb, sc = read_state(a), read_state(b), read_state(c)
    assert sa.features.shape == (NUM_FEATURES,)
    np.testing.assert_array_equal(sa.facts, sb.facts)
    np.testing.assert_allclose(sa.features, sb.features)
    np.testing.assert_array_equal(a.model.geom_rgba, b.model.geom_rgba)
    assert not np.allclose(sa.features, sc.features)
    assert not np.array_equal(a.model.geom_rgba, c.model.geom_rgba)


def test_overfull_placement_is_a_clear_error_not_a_crash():
    k = Kitchen()
    crowded = Placement("sink", {o: "counter_microwave" for o in ("mug", "apple", "cup", "bowl", "tomato", "pan")})
    with pytest.raises(SceneError, match="does not fit|settled"):
        k.reset(crowded, seed=0, max_attempts=2)


def test_dishes_start_towards_the_basins_walls(kitchen):
    """The basin's middle is left free at the start: a cup left there leaves no room for the pan
    once the bowl is out (the T5 sweep's 'no room for the pan in sink_basin')."""
    from uamcts.sim.fixtures import PLACEMENT_WALL_MARGIN

    snap = kitchen.snapshot()
    try:
        for seed in range(6):
            kitchen.reset(Placement("sink", {"bowl": "sink_basin", "cup": "sink_basin"}), seed=seed)
            c, R, half = kitchen.region_frame("sink_basin")
            for o in ("bowl", "cup"):
                # the band the sampler draws centres from
                margin = max(kitchen.km.objects[o].geometry.footprint_radius, *PLACEMENT_WALL_MARGIN["sink_basin"])
                x, y = (R.T @ (kitchen.object_position(o) - c))[:2]
                assert max(abs(x) / (half[0] - margin), abs(y) / (half[1] - margin)) > 0.5, (seed, o)  # in the outer half, near a wall
    finally:
        kitchen.restore(snap)


def test_the_gripper_opens_part_of_the_way(fresh):
    """``servo.gripper_opening`` scales the open command (a hand rolled beside a wall comes down
    half open); a restored snapshot opens fully again."""
    r = fresh.km.robot
    snap = fresh.snapshot()
    fresh.servo.gripper_closed = False
    fresh.servo.gripper_opening = 0.5
    fresh.step(300)
    half = fresh.data.ctrl[r.gripper_actuators].copy()
    expected = r.gripper_ctrl_closed + 0.5 * (r.gripper_ctrl_open - r.gripper_ctrl_closed)
    assert np.allclose(half, expected)

    def finger_gap():
        a, b = (fresh.model.geom(f"gripper0_finger{i}_collision").id for i in (1, 2))
        return float(np.linalg.norm(fresh.data.geom_xpos[a] - fresh.data.geom_xpos[b]))

    gap_half = finger_gap()
    fresh.restore(snap)
    assert fresh.servo.gripper_opening == 1.0
    fresh.servo.gripper_closed = False
    fresh.step(300)
    assert np.allclose(fresh.data.ctrl[r.gripper_actuators], r.gripper_ctrl_open)
    assert finger_gap() > gap_half + 0.015  # the fingers really stood closer together


def test_there_is_no_air_drag(kitchen):
    """robosuite's world sets air's density; with its placeholder inertias MuJoCo's fluid model
    dragged the wrist with most of its torque. The kitchen has no air: a spinning wrist feels
    no fluid force."""
    import mujoco

    assert kitchen.model.opt.density == 0.0 and kitchen.model.opt.viscosity == 0.0
    d = mujoco.MjData(kitchen.model)
    d.qpos[:] = kitchen.data.qpos
    d.qvel[kitchen.km.robot.arm_dof[-1]] = 2.0
    mujoco.mj_forward(kitchen.model, d)
    assert np.abs(d.qfrc_fluid).max() == 0.0


def test_a_cut_slice_lies_beside_its_loaf(kitchen):
    for seed in range(3):
        kitchen.reset(Placement("fridge", {"bread": "counter_fridge"}), seed=seed)
        assert kitchen.slice("bread")
        loaf, piece = kitchen.object_position("bread"), kitchen.object_position("bread_slice")
        geo = kitchen.km.objects
        reach = geo["bread"].geometry.footprint_radius + geo["bread_slice"].geometry.footprint_radius
        gap = np.linalg.norm((piece - loaf)[:2]) - reach
        assert 0.0 < gap <= kitchen.BESIDE_GAP + 1e-9
        kitchen.step(250)  # half a second: it comes to rest on the counter, by the loaf
        assert object_location(kitchen, "bread_slice") == "counter_fridge"


def test_a_crowded_draw_is_redrawn_until_it_fits(kitchen):
    """T5 seed 111 draws the pan, a mug and a sponge into the cabinet seven times before a draw
    fits (it crashed a 1,000-episode sweep when only 6 were tried); the reset is deterministic."""
    from uamcts.sim.kitchen import INITIAL_REDRAWS
    from uamcts.domain.tasks import get_task

    assert INITIAL_REDRAWS >= 8
    first = kitchen.reset_task(get_task("T5"), 111)
    again = kitchen.reset_task(get_task("T5"), 111)
    assert first.placement == again.placement
    assert object_location(kitchen, "pan") == first.placement["pan"]


def test_a_pan_in_a_cupboard_lies_whole_inside_it_with_its_handle_in_reach(kitchen):
    """Placed by its centre, the pan's handle went through the cabinet's closed door, which
    dragged the pan round when it opened; a sponge was set down in front of the handle. The pan
    in a walled receptacle is placed by its grasp: the handle's end in the reachable band, the
    whole pan inside the region, the way in to the handle free."""
    import mujoco

    from uamcts.sim.fixtures import PLACEMENT_WALL_MARGIN, placement_depth

    m, d = kitchen.model, kitchen.data
    pan = kitchen.km.objects["pan"]
    door = [g for g in range(m.ngeom) if m.geom(g).name.startswith("cabinet_door") and m.geom_contype[g]]
    assert door
    for seed in range(3):
        kitchen.reset(Placement("fridge", {"pan": "cabinet"}), seed=seed)
        assert object_location(kitchen, "pan") == "cabinet"
        for g in pan.geoms:
            for h in door:
                assert mujoco.mj_geomDistance(m, d, int(g), int(h), 0.05, None) > 0.0
        c, R, half = kitchen.region_frame("cabinet")
        grasp = R.T @ (d.site_xpos[pan.grasp_site] - c)
        wall_x, wall_y = PLACEMENT_WALL_MARGIN["cabinet"]
        assert abs(grasp[0]) <= half[0] - wall_x + 1e-6
        assert -half[1] + wall_y - 1e-6 <= grasp[1] <= -half[1] + placement_depth("cabinet") + 1e-6
    # in the wider fridge a sponge fits beside it, never on the way in to the handle
    for seed in range(3):
        kitchen.reset(Placement("sink", {"pan": "fridge", "sponge": "fridge"}), seed=seed)
        c, R, half = kitchen.region_frame("fridge")
        grasp = R.T @ (d.site_xpos[pan.grasp_site] - c)
        sponge = R.T @ (kitchen.object_position("sponge") - c)
        in_line = abs(sponge[0] - grasp[0]) < kitchen.WAY_IN_RADIUS + 0.06
        assert not (in_line and sponge[1] < grasp[1])


def test_resting_objects_do_not_creep_round(kitchen):
    """Without torsional friction MuJoCo's soft contacts let a resting pan turn 14 degrees in
    20 s (its handle's end 3 cm sideways), a bowl 23 and a mug 10."""
    from uamcts.sim.objects import TORSIONAL_FRICTION

    kitchen.reset(Placement("fridge", {"pan": "cabinet", "mug": "dining_table", "bowl": "sink_basin"}), seed=0)
    m, d = kitchen.model, kitchen.data
    for name in ("pan", "mug", "bowl"):
        geoms = kitchen.km.objects[name].geoms
        assert set(m.geom_condim[geoms].tolist()) == {4}
        assert np.allclose(m.geom_friction[geoms, 1], TORSIONAL_FRICTION)
    before = {n: d.xquat[kitchen.km.objects[n].body].copy() for n in ("pan", "mug", "bowl")}
    kitchen.step(5000)  # 10 s
    for name, q0 in before.items():
        turned = 2 * np.degrees(np.arccos(min(1.0, abs(float(q0 @ d.xquat[kitchen.km.objects[name].body])))))
        assert turned < 3.0, (name, turned)


def test_a_robot_spec_keeps_its_torso_inside_the_travel():
    """A torso on the end of its travel made the IK's quadratic program infeasible (every joint
    is under mink's ConfigurationLimit): a spec must keep it a centimetre inside."""
    from uamcts.errors import ConfigError
    from uamcts.sim.robots import ROBOTS, TORSO_MARGIN, TORSO_TRAVEL, RobotSpec

    for spec in ROBOTS.values():
        assert TORSO_TRAVEL[0] + TORSO_MARGIN <= spec.torso_height <= TORSO_TRAVEL[1] - TORSO_MARGIN
    with pytest.raises(ConfigError, match="torso_height"):
        RobotSpec("X", "UR5e", "PandaGripper", home=(0.0,) * 6, torso_height=0.34)
