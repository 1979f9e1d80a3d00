"""Planning helpers of the primitives: footprints of held objects, levelling a tilted hold,
and the door whose handle faces away once it has swung open (the close(fridge) failure of the
sweep: the joint-space way to the handle swept the arm through the open door)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uamcts.sim.kitchen import Placement
from uamcts.sim.predicates import read_state
from uamcts.skills.motion import MotionFailure
from uamcts.skills.primitives import doors, hand, pick, place

FRIDGE = Placement("fridge", {"apple": "dining_table"})


def test_distance_to_a_rectangle():
    u, w = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    assert place._to_rectangle(np.array([0.05, 0.01, 0.0]), u, w, 0.11, 0.035) == 0.0  # inside
    assert place._to_rectangle(np.array([0.21, 0.0, 0.0]), u, w, 0.11, 0.035) == pytest.approx(0.10)
    assert place._to_rectangle(np.array([0.14, 0.075, 0.0]), u, w, 0.11, 0.035) == pytest.approx(0.05)


def test_the_pans_footprint_is_a_dish_and_a_thin_handle(kitchen, ex):
    kitchen.reset(FRIDGE, seed=0)
    circles = place._footprint_circles(ex.motion, "pan")
    radii = sorted(r for _, r in circles)
    assert radii[-1] == pytest.approx(0.075)  # the dish
    assert all(r < 0.02 for r in radii[:-1])  # the handle: a row of small circles, not one disc
    reach = max(np.linalg.norm(c) + r for c, r in circles)
    assert 0.18 <= reach <= 0.21  # to the handle's end
    # turned by a right angle about its origin, the footprint turns with it
    Rz = hand.axis_rotation((0, 0, 1), math.pi / 2)
    turned = place._footprint_circles(ex.motion, "pan", Rz)
    for (a, ra), (b, rb) in zip(circles, turned):
        assert rb == pytest.approx(ra)
        assert np.allclose(b, (Rz @ np.append(a, 0.0))[:2], atol=1e-9)


def test_levelling_stands_a_tilted_object_upright(kitchen, ex):
    kitchen.reset(FRIDGE, seed=0)
    oi = kitchen.km.objects["pan"]
    d = kitchen.data
    assert np.allclose(place._levelling(ex.motion, "pan"), np.eye(3))  # upright already
    tilt = math.radians(30)
    d.qpos[oi.qpos + 3: oi.qpos + 7] = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)
    import mujoco

    mujoco.mj_kinematics(kitchen.model, d)
    turn = place._levelling(ex.motion, "pan")
    z = d.xmat[oi.body].reshape(3, 3)[:, 2]
    assert (turn @ z) == pytest.approx([0.0, 0.0, 1.0], abs=1e-9)
    assert math.acos((np.trace(turn) - 1) / 2) == pytest.approx(tilt, abs=1e-9)


def test_close_the_fridge_after_opening_it(kitchen, ex):
    """Once open, the fridge door's handle faces away from the robot: the hand must come round
    the door's free edge, not through the panel (which would swing the door away)."""
    kitchen.reset(FRIDGE, seed=0)
    kitchen.servo.gripper_closed = False
    o = ex.execute("open(fridge)")
    assert o.success, f"{o.violation}: {o.detail}"
    assert read_state(kitchen).holds("open", "fridge")
    o = ex.execute("close(fridge)")
    assert o.success, f"{o.violation}: {o.detail}"
    s = read_state(kitchen)
    assert not s.holds("open", "fridge") and s.holds("at", "fridge")


# the put(fridge) posture of the sweep's T2 timeouts: the elbow folded 2.5 cm into the shoulder's
# hull; the servo stalled against it ("arm did not reach its target")
FOLDED = np.array([-0.83, -0.39, 1.06, -3.07, -0.66, 3.46, 1.75])


def test_a_pose_folded_into_itself_is_refused(kitchen, ex, monkeypatch):
    kitchen.reset(Placement("dining_table", {"apple": "fridge"}), seed=0)  # nothing within reach
    mo = ex.motion
    home = np.array(kitchen.robot_spec.home, float)
    assert not mo.pose_collides(home)
    assert mo.pose_collides(FOLDED)
    # ...for the links' contact alone, no fixture is near
    monkeypatch.setattr(mo, "SELF_CLEARANCE", -1.0)
    assert not mo.pose_collides(FOLDED)


def test_paths_are_followed_no_faster_than_the_lag_allows(ex):
    mo = ex.motion
    assert np.all(mo.path_joint_speed <= mo.PATH_JOINT_SPEED)
    assert np.all(mo.path_joint_speed <= mo.joint_speed)


def test_fingers_close_across_a_slices_faces_not_its_diagonal(kitchen, ex):
    import mujoco

    from uamcts.sim.geometry import yaw_quat

    kitchen.reset(FRIDGE, seed=0)
    oi = kitchen.km.objects["bread_slice"]
    d = kitchen.data
    _, left = hand.base_axes(ex.motion)
    for yaw in (0.3, math.pi / 4 + 0.05, 2.0):
        d.qpos[oi.qpos + 3: oi.qpos + 7] = yaw_quat(yaw)
        mujoco.mj_kinematics(kitchen.model, d)
        u = pick._object_closing_axis(ex.motion, "bread_slice")
        R = d.xmat[oi.body].reshape(3, 3)
        assert max(abs(u @ R[:, 0]), abs(u @ R[:, 1])) == pytest.approx(1.0, abs=1e-6)
        # of the two faces, the pair whose normal is nearer the reach's left
        assert abs(u @ left) >= math.cos(math.pi / 4) - 0.06


def test_a_roomy_plan_keeps_more_clearance_and_names_what_blocks(kitchen, ex):
    """Lowering the hand towards the counter beside the fridge: there is a height the ordinary
    clearance accepts and ``roomy`` refuses, every pose the ordinary clearance refuses is refused
    roomily too, and a refusal names the fixture and the robot geom that meet."""
    kitchen.reset(FRIDGE, seed=0)
    mo = ex.motion
    # as the executor does before every action: the check model's fixtures to this episode's
    # jittered places (without it the test checked against whatever episode ran before it)
    mo.sync_check_model()
    c, _, half = kitchen.region_frame("counter_fridge")
    top = c.copy()
    top[2] = c[2] - half[2]
    R = hand.down_rotation(mo, np.array([1.0, 0.0, 0.0]))
    band = []
    for h in np.arange(0.15, 0.0, -0.003):
        q = mo.solve_pose(top + np.array([0.0, 0.0, h]), R, check_path=False)
        assert not isinstance(q, MotionFailure), q
        tight = mo.pose_collides(q)
        with mo.roomy():
            assert mo.plan_clearance == mo.ROOMY_CLEARANCE
            roomy = mo.pose_collides(q)
        assert mo.plan_clearance == mo.PLAN_CLEARANCE
        assert roomy or not tight
        if roomy and not tight:
            band.append(h)
        if tight:
            fixture, robot = mo.last_blocker.split(" / ")
            m = kitchen.model
            assert fixture in {m.geom(int(g)).name for g in kitchen.km.fixture_geoms}, mo.last_blocker
            assert robot in {m.geom(int(g)).name for g in kitchen.km.robot.robot_geoms}, mo.last_blocker
            break
    assert band, "no height between the two clearances"
    assert tight, "the hand reached the counter's top without touching it"


def test_roomy_restores_the_clearance_after_an_error(ex):
    mo = ex.motion
    with pytest.raises(RuntimeError):
        with mo.roomy():
            raise RuntimeError("inside")
    assert mo.plan_clearance == mo.PLAN_CLEARANCE


def test_an_off_centre_footprint_must_lie_inside_and_clear():
    c, R, half = np.zeros(3), np.eye(3), np.array([0.16, 0.22, 0.1])
    knife = [(np.array([0.0, y]), 0.017) for y in (-0.078, -0.034)] + [(np.array([0.0, 0.108]), 0.003)]
    assert place._footprint_fits(np.zeros(3), knife, c, R, half, [])
    # the blade's tip within SURFACE_EDGE of the far side (the fridge's wall beside its counter)
    tip_at = half[1] - place.SURFACE_EDGE / 2 - 0.003
    assert not place._footprint_fits(np.array([0.0, tip_at - 0.108, 0.0]), knife, c, R, half, [])
    # the handle over a slice lying beside the origin
    assert not place._footprint_fits(np.zeros(3), knife, c, R, half, [(np.array([0.03, -0.07, 0.0]), 0.05)])
    assert place._footprint_fits(np.zeros(3), knife, c, R, half, [(np.array([0.12, -0.07, 0.0]), 0.05)])


def test_clearance_agrees_with_the_collision_check(kitchen, ex):
    """``pose_clearance`` is the distance ``pose_collides`` judges: below the plan's clearance
    exactly where the check refuses the pose; it shrinks as the hand comes down on the counter."""
    kitchen.reset(FRIDGE, seed=0)
    mo = ex.motion
    # as the executor does before every action: the check model's fixtures to this episode's
    # jittered places (without it the test checked against whatever episode ran before it)
    mo.sync_check_model()
    c, _, half = kitchen.region_frame("counter_fridge")
    R = hand.down_rotation(mo, np.array([1.0, 0.0, 0.0]))
    seen = []
    for h in np.arange(0.15, 0.0, -0.01):
        q = mo.solve_pose(np.array([c[0], c[1], c[2] - half[2] + h]), R, check_path=False)
        clearance = mo.pose_clearance(q)
        assert 0.0 - 0.05 < clearance <= mo.CLEARANCE_HORIZON
        assert (clearance < mo.PLAN_CLEARANCE) == mo.pose_collides(q)
        seen.append(clearance)
        if clearance < 0:
            break
    assert seen[0] == mo.CLEARANCE_HORIZON  # far above: nothing within the horizon
    assert min(seen) < mo.PLAN_CLEARANCE
    start = mo.solve_pose(np.array([c[0], c[1], c[2] - half[2] + 0.15]), R, check_path=False)
    assert mo.joint_path_clearance(start, q) == pytest.approx(min(mo.pose_clearance(start + t * (q - start))
                                                                  for t in np.linspace(0, 1, 20)[1:]))


def test_a_plan_clear_of_objects_keeps_the_hand_off_loose_objects(kitchen, ex):
    """Coming down on the loaf: the fixtures-only check accepts the hand just above it (loose
    objects are not fixtures), ``clear_of_objects`` refuses it and names the loaf's geom and the
    robot's, the loaf as the one being grasped (``touchable``) is exempt, and the check is as
    before after the block."""
    kitchen.reset(Placement("fridge", {"bread": "counter_fridge"}), seed=0)
    mo = ex.motion
    top = kitchen.object_position("bread")
    loaf = {kitchen.model.geom(int(g)).name for g in kitchen.km.objects["bread"].geoms}
    robot = {kitchen.model.geom(int(g)).name for g in kitchen.km.robot.robot_geoms}
    R = hand.down_rotation(mo, np.array([1.0, 0.0, 0.0]))
    refused_at = None
    for h in np.arange(0.25, 0.0, -0.005):
        q = mo.solve_pose(top + np.array([0.0, 0.0, h]), R, check_path=False)
        assert not isinstance(q, MotionFailure), q
        if mo.pose_collides(q):
            break  # the counter (a fixture) from here down
        with mo.clear_of_objects(touchable=("bread",)):
            assert not mo.pose_collides(q)
        with mo.clear_of_objects():
            if mo.pose_collides(q):
                refused_at = h
                assert mo.last_blocker_kind == "an object"
                obj, link = mo.last_blocker.split(" / ")
                assert obj in loaf and link in robot, mo.last_blocker
                break
    assert refused_at is not None, "the hand came down on the loaf unrefused"
    assert not mo.pose_collides(q)  # outside the block, fixtures only again
    assert mo._object_obstacles is None


def test_clear_of_objects_ends_with_its_block_even_after_an_error(ex):
    mo = ex.motion
    with pytest.raises(RuntimeError):
        with mo.clear_of_objects():
            assert mo._object_obstacles is not None
            raise RuntimeError("inside")
    assert mo._object_obstacles is None
    with mo.clear_of_objects(enabled=False):
        assert mo._object_obstacles is None


def test_the_check_model_holds_a_grasped_object_where_the_hand_holds_it(kitchen, ex):
    """The weld's relative pose is set on the live model when a grasp closes; the planner's
    copy kept the pose compiled with the object parked 12 m away, so a carried pan was never
    checked where it was (it swung into the faucet's spout on a way "planned clear")."""
    from uamcts.skills import grasp as g
    from uamcts.skills.config import GraspMode

    kitchen.reset(Placement("sink", {"pan": "counter_sink"}), seed=0)
    oi = kitchen.km.objects["pan"]
    g.attach(kitchen, "pan", oi.body, GraspMode.ASSISTED)
    kitchen.grasped = "pan"
    try:
        q = kitchen.data.qpos[kitchen.km.robot.arm_qpos].copy()
        ex.motion._scratch_contacts(q, 0.0)
        assert np.allclose(ex.motion._scratch.xpos[oi.body], kitchen.data.xpos[oi.body], atol=1e-6)
    finally:
        g.detach_all(kitchen)
        kitchen.grasped = None


def test_the_check_model_follows_the_fixtures_to_each_episode(kitchen, ex):
    """A reset may move the modules (the per-episode jitter); the planner's copy of the model is
    made once per executor and must follow them before a primitive plans."""
    mo = ex.motion
    kitchen.reset(Placement("sink", {"pan": "counter_sink"}), seed=1)
    body = kitchen.model.body("fridge_body_root").id
    saved = kitchen.model.body_pos[body].copy()
    try:
        kitchen.model.body_pos[body, 0] += 0.01  # as a reset's jitter would
        assert not np.array_equal(mo._check_model.body_pos, kitchen.model.body_pos)
        ex.execute("navigate(sink)")
        assert np.array_equal(mo._check_model.body_pos, kitchen.model.body_pos)
        assert np.array_equal(mo._check_model.body_quat, kitchen.model.body_quat)
    finally:
        kitchen.model.body_pos[body] = saved


def test_the_door_clearance_finds_the_forearm_of_any_arm():
    """The elbow and forearm are found by joint, not by the Panda's link names: with the IIWA
    ("link_3") the door check found no links and raised an IndexError out of open(fridge)."""
    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.skills.executor import Executor

    k = Kitchen(KitchenConfig(robot="IIWA"))
    k.reset(FRIDGE, seed=0)
    mo = Executor(k).motion
    clearance = doors._door_clearance(mo, "fridge.joint", 1.0)
    home = np.array(k.robot_spec.home, float)
    value = clearance(np.eye(3), [home, home])
    assert np.isfinite(value)


def test_the_ur5e_stands_with_its_upper_arm_right_of_the_base():
    """The UR5e's shoulder offset puts its upper arm 19 cm to one side at home. On the left
    (robosuite's own branch) it met the fridge door, which swings open towards the robot's
    left, on the way back to the station after opening it; its home and frontal seeds are in
    the branch with the upper arm on the right, and give the Panda's hand poses."""
    import mujoco

    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.skills.executor import Executor

    k = Kitchen(KitchenConfig(robot="UR5e"))
    k.reset(FRIDGE, seed=0)
    mo = Executor(k).motion
    m = mo.ik.config.model
    upper_arm = m.geom("robot0_upperarm_col").id
    panda = Kitchen(KitchenConfig())
    panda.reset(FRIDGE, seed=0)
    panda_mo = Executor(panda).motion
    b = k.base_pose()
    left = np.array([-math.sin(b.yaw), math.cos(b.yaw), 0.0])
    for q, q_panda in zip((k.robot_spec.home,) + k.robot_spec.front_seeds,
                          (panda.robot_spec.home,) + panda.robot_spec.front_seeds):
        pos, R = mo.ik.forward(np.array(q, float))
        mujoco.mj_kinematics(m, mo.ik.config.data)
        side = (mo.ik.config.data.geom_xpos[upper_arm] - np.array([b.x, b.y, 0.0])) @ left
        assert side < -0.08
        pos_panda, R_panda = panda_mo.ik.forward(np.array(q_panda, float))
        assert np.linalg.norm(pos - pos_panda) < 0.01 and np.abs(R - R_panda).max() < 0.02


# a UR5e in robosuite's own branch, its upper arm on the left (the spec before it was moved to
# the right-hand branch): at the end of the microwave door's arc its forearm is on the door's
# inner side from every one of these posture seeds
UR5E_LEFT_BRANCH = dict(
    home=(-0.56, -2.28, 2.25, -1.63, -1.52, -2.13),
    front_seeds=((-0.29, -1.43, 1.61, -0.25, -1.86, -3.16), (-0.34, -1.63, 1.54, -0.04, -1.91, -1.61),
                 (-0.37, -1.35, 2.19, -4.06, 1.94, -3.17), (-0.23, -1.08, 1.84, -2.23, -1.59, -1.80)),
)


@pytest.mark.slow
def test_a_door_no_posture_seed_clears_is_opened_from_a_restart(monkeypatch):
    """When no posture seed's IK branch keeps the arm clear of a door along its arc, the random
    restarts are tried: they find a branch with the forearm clear, and the door opens in
    physics. Without the restarts it is refused, before anything moves."""
    import dataclasses

    from uamcts.sim import robots
    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.skills.executor import Executor

    monkeypatch.setitem(robots.ROBOTS, "UR5e", dataclasses.replace(robots.ROBOTS["UR5e"], **UR5E_LEFT_BRANCH))
    k = Kitchen(KitchenConfig(robot="UR5e"))
    microwave = Placement("microwave", {"mug": "counter_sink"})
    k.reset(microwave, seed=0)
    ex = Executor(k)
    k.servo.gripper_closed = False
    o = ex.execute("open(microwave)")
    assert o.success, f"{o.violation}: {o.detail}"
    assert read_state(k).holds("open", "microwave")

    k.reset(microwave, seed=0)
    monkeypatch.setattr(type(ex.motion), "restart_seeds", lambda self: [])
    o = ex.execute("open(microwave)")
    assert not o.success and o.violation.value == "unreachable" and "clear of the door" in o.detail
    assert not read_state(k).holds("open", "microwave")


def test_a_continuous_joint_keeps_its_target():
    """Kinova3's joints 1, 3, 5 and 7 turn without limits, and MuJoCo gives such a joint the
    range [0, 0]: clipped to it, every target of those joints became 0, and the arm swung out of
    its home posture on the first move (into the open fridge door)."""
    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.skills.executor import Executor

    k = Kitchen(KitchenConfig(robot="Kinova3"))
    k.reset(FRIDGE, seed=0)
    mo = Executor(k).motion
    home = np.array(k.robot_spec.home, float)
    assert np.allclose(mo._clip(home), home)
    turned = home + np.array([2.5, 0.0, -2.5, 0.0, 3.0, 0.0, -3.0])
    assert np.allclose(mo._clip(turned), turned)
    assert np.all(np.isfinite(mo._q_lo)) and np.all(mo._q_hi - mo._q_lo > 2.0)


def test_restart_seeds_are_fixed_and_inside_the_limits(kitchen):
    """The random IK restarts tried when no posture seed plans a clear way are the same on every
    call (episodes stay deterministic) and lie inside the joint limits."""
    from uamcts.skills.executor import Executor

    mo = Executor(kitchen).motion
    a, b = mo.restart_seeds(), Executor(kitchen).motion.restart_seeds()
    assert len(a) == mo.RESTART_SEEDS
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    q = np.array(a)
    assert np.all(q >= mo._q_lo) and np.all(q <= mo._q_hi)
    assert np.ptp(q, axis=0).min() > 1.0  # spread over the joint space, not one posture


def test_planning_limits_bound_the_ik_and_the_joint_targets():
    """A UR5e's joints turn two full turns each; its shoulder lift is planned in [-pi, 0] (from a
    random start, IK landed with the shoulder turned over backwards, the forearm pressed against
    the fridge door). The physics model keeps the arm's own limits."""
    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.skills.executor import Executor

    k = Kitchen(KitchenConfig(robot="UR5e"))
    k.reset(FRIDGE, seed=0)
    mo = Executor(k).motion
    (index, low, high), = k.robot_spec.planning_limits
    assert mo._q_lo[index] >= low and mo._q_hi[index] <= high
    ik_joint = [j for j in range(mo.ik.model.njnt) if mo.ik.model.joint(j).name.startswith("robot0_")][index]
    assert tuple(mo.ik.model.jnt_range[ik_joint]) == (low, high) and mo.ik.model.jnt_limited[ik_joint]
    assert k.model.jnt_range[k.km.robot.arm_joints[index], 1] > high + 1.0
    # every random restart lies inside them, and a pose whose nearest solution needs the
    # shoulder lifted past 0 is solved inside them
    assert all(low <= q[index] <= high for q in mo.restart_seeds())
    pos, R = mo.hand_pose()
    for q in mo.ik.solve_all(pos + np.array([0.0, 0.0, 0.25]), R, [np.array(k.robot_spec.home, float)] + mo.restart_seeds()[:8]):
        assert low - 1e-6 <= q.q[index] <= high + 1e-6
    assert k.robot_spec.elbow_joints == (1, 2, 3)


@pytest.mark.slow
def test_a_ur5e_takes_an_apple_from_the_far_side_of_the_fridge_with_its_hand_turned(monkeypatch):
    """T4 seed 3 starts with the apple on the fridge's far side from its station (10 cm left
    of the middle). Straight in, at every pitch, the UR5e's wrist meets the roof on the way;
    the hand turned towards the apple's side takes it. The expert's own first three steps."""
    from uamcts.skills.env import KitchenEnv
    from uamcts.skills.executor import resolve_action

    env = KitchenEnv("T4", robot="UR5e")

    def first_steps():
        env.reset(seed=3)
        outcomes = [env.step(resolve_action(a).index)[4]["outcome"] for a in ("navigate(fridge)", "open(fridge)", "pickup(apple)")]
        assert outcomes[0].success and outcomes[1].success
        return outcomes[2]

    o = first_steps()
    assert o.success, f"{o.violation}: {o.detail}"
    assert read_state(env.kitchen).holds("holding", "apple")
    monkeypatch.setattr(pick, "ROOFED_YAWS", ())
    o = first_steps()
    assert not o.success and o.violation.value == "collision"
    env.close()
