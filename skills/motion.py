"""The lean control loop: Cartesian paths through IK, base paths, gripper, and the monitors.

A motion never raises: it returns ``None`` when it completed, or a :class:`MotionFailure` naming
the violation (collision, drop, unreachable, timeout, sim_unstable). Paths are solved by IK
*before* the robot moves (an unreachable waypoint fails the motion without moving), then
executed by interpolating joint targets at every physics step; the servo (PD + gravity
compensation) tracks them.
"""

from __future__ import annotations

import contextlib
import copy
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from uamcts.errors import SceneError
from uamcts.sim.geometry import Pose2D, wrap_angle
from uamcts.domain.outcome import Violation
from uamcts.skills import grasp as _grasp
from uamcts.skills.config import SkillConfig
from uamcts.skills.ik import ArmIK


# The revision of how the motions move the robot in physics. Bump it with any change that moves
# the robot differently (each validated by an expert sweep, docs/skills.md): it is hashed into a
# physics episode's configuration (AgentConfig.to_dict), so a results directory of one revision is
# never resumed with episodes of another under the same hash.
#   1: the base stops at the aisle and turns in place (the physics tables before commit 277621d)
#   2: the base turns while it travels along the aisle; a tucked, still arm is not held at home
MOTION_REVISION = 2


# geom kinds for the collision monitor (bit flags: a robot-fixture contact ORs to both)
_ROBOT, _FIXTURE = 1, 2
_ROBOT_FIXTURE = _ROBOT | _FIXTURE


@dataclass(frozen=True)
class MotionFailure:
    violation: Violation
    detail: str


def _rot_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def _slerp_matrix(Ra: np.ndarray, Rb: np.ndarray, t: float) -> np.ndarray:
    """Rotation a fraction t of the way from Ra to Rb (axis-angle interpolation)."""
    Rrel = Ra.T @ Rb
    angle = _rot_angle(np.eye(3), Rrel)
    if angle < 1e-6:
        return Ra.copy()
    axis = np.array([Rrel[2, 1] - Rrel[1, 2], Rrel[0, 2] - Rrel[2, 0], Rrel[1, 0] - Rrel[0, 1]])
    n = np.linalg.norm(axis)
    if n < 1e-9:  # angle ~ pi: pick any perpendicular axis from the symmetric part
        w, v = np.linalg.eigh(Rrel + Rrel.T)
        axis = v[:, np.argmax(w)]
    else:
        axis = axis / n
    a = t * angle
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return Ra @ (np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * K @ K)


class Motion:
    # the object-state rules (clean, hot, the microwave's latch) are applied this often: every
    # 10 steps of 2 ms when they were written
    STATE_UPDATE_SECONDS = 0.02
    PLAN_CLEARANCE = 0.006  # metres a planned pose keeps from fixtures (see _check_model)
    # the clearance a skill asks for first, falling back to PLAN_CLEARANCE where nothing plans
    # with it (see ``roomy``): measured, a forearm planned 6.2 mm under the cabinet's roof met it
    # after 1.6 cm-rad of tracking lag, and fingertips brushing the drawer's floor dragged its
    # tray 5 mm onto a wrist planned beside its front
    ROOMY_CLEARANCE = 0.012
    # a planned pose whose links touch each other (the elbow folded onto the shoulder, the hand
    # on the forearm) is rejected too: the servo cannot push a link through another, so such a
    # target is never reached ("arm did not reach its target"). The links' convex hulls are
    # fuller than the links: measured, the wrist (link 7) passes 1.2 cm inside the forearm's
    # (link 5) hull on a home move that physics makes freely, and an elbow folded 2.5 cm into the
    # shoulder's (link 2) hull stalls the servo; a hull overlap counts beyond this depth
    SELF_CLEARANCE = -0.015

    """Motion primitives over one Kitchen. ``allowed_geoms`` are fixture geoms the robot may
    touch in the current primitive (the handle it grasps, the button it presses)."""

    def __init__(self, kitchen, config: SkillConfig):
        self.k = kitchen
        self.cfg = config
        self.ik = ArmIK(kitchen)
        self.allowed_geoms: set[int] = set()  # may be touched freely (the handle being grasped)
        self.target_geoms: set[int] = set()  # the action's own fixture: brushing is not a collision
        self.steps = 0  # physics steps taken in the current primitive
        # ``hook(steps)`` after every physics step (the world's after_substep observers); they
        # read the simulation and never change it
        self.substep_hooks: list = []
        self.dt = float(kitchen.model.opt.timestep)  # durations below become step counts with it
        # monitors and object-state rules run at a fixed simulated cadence, whatever the step
        self.monitor_every = max(1, round(config.monitor_seconds / self.dt))
        self.state_update_every = max(1, round(self.STATE_UPDATE_SECONDS / self.dt))
        self._robot = kitchen.km.robot_geom_mask  # read only: shared by the kitchen's readers
        self._fixture = np.zeros(kitchen.model.ngeom, dtype=bool)
        self._fixture[kitchen.km.fixture_geoms] = True
        # per geom: _ROBOT, _FIXTURE or 0 (an object, the floor); a contact whose two kinds OR to
        # _ROBOT_FIXTURE is the robot touching a fixture (the monitor's test, see _check)
        self._geom_kind = np.zeros(kitchen.model.ngeom, dtype=np.int8)
        self._geom_kind[self._robot] = _ROBOT
        self._geom_kind[self._fixture] = _FIXTURE
        if np.any(self._robot & self._fixture):
            raise SceneError("a geom is counted both as the robot's and as a fixture's")
        # views of MjData the monitor reads at every check (taken once: an attribute lookup on
        # MjData builds a fresh wrapper each time)
        self._data = kitchen.data
        self._qacc = kitchen.data.qacc
        self._warnings = kitchen.data.warning.number
        self._timeout_key: tuple[float, float] | None = None
        self._timeout_steps = 0
        self._carrying: str | None = None  # object that must stay in the hand (drop monitor)
        self._slip: _grasp.SlipWatch | None = None  # its hold, watched (friction grasps only)
        # radians the wrist turned a held object for the base's way (primitives.stations), to
        # be undone once it is clear; 0 when nothing is turned
        self.held_turn = 0.0
        # joint targets are kept 0.02 rad inside the limits; a continuous joint (Kinova3's 1, 3,
        # 5 and 7) has jnt_range [0, 0] with jnt_limited 0, so it gets one turn either way
        arm_joints = kitchen.km.robot.arm_joints
        rng = kitchen.model.jnt_range[arm_joints].copy()
        continuous = kitchen.model.jnt_limited[arm_joints] == 0
        rng[continuous] = (-2 * math.pi, 2 * math.pi)
        for index, low, high in kitchen.robot_spec.planning_limits:
            rng[index] = (max(rng[index, 0], low), min(rng[index, 1], high))
        self._q_lo, self._q_hi = rng[:, 0] + 0.02, rng[:, 1] - 0.02
        self._restart_seeds: list[np.ndarray] | None = None
        # collision checks of planned poses run on a copy of the model whose robot geoms carry a
        # margin: a plan must clear every fixture by PLAN_CLEARANCE, since tracking is never exact
        # and a grazing contact under a stiff servo already pushes with hundreds of newtons
        self._check_model = copy.deepcopy(kitchen.model)
        self._check_model.geom_margin[kitchen.km.robot.robot_geoms] = self.CLEARANCE_HORIZON
        self.plan_clearance = self.PLAN_CLEARANCE  # the clearance pose_collides asks for now
        self.last_blocker = ""  # "fixture geom / robot geom" of the last pose found colliding
        self.last_blocker_kind = "a fixture"  # or "an object", "itself"
        # loose objects a planned pose keeps the robot clear of (see ``clear_of_objects``): None,
        # or a mask over geoms
        self._object_obstacles: np.ndarray | None = None
        self._object_geoms = {name: np.asarray(oi.geoms, int) for name, oi in kitchen.km.objects.items()}
        self._scratch = mujoco.MjData(self._check_model)
        # wall time spent inside mj_step alone (the overhead figure's denominator)
        self.physics_seconds = 0.0
        # joint speeds the servo follows with its velocity feed-forward (the 12 N m wrist joints
        # are the slowest)
        lim = kitchen.model.actuator_ctrlrange[kitchen.km.robot.arm_actuators, 1]
        self.joint_speed = np.where(lim > 20, 1.6, 1.3)
        # holding an object (a mug on a wrist turned 1.4 rad) the wrist joints saturate their 12 N m
        # and lag: measured, 1.43 rad behind its target mid-move, the hand swept into the faucet
        self.carry_joint_speed = np.where(lim > 20, 1.6, 0.8)
        # along a Cartesian path the servo lags its target in proportion to the joint speed; the
        # plan's clearance holds only if the lag stays under it: measured, a shoulder swinging at
        # 1.3 rad/s lags 0.03 rad (2 cm at the forearm) and knocks a cupboard's roof, at 0.6 rad/s
        # it does not. An ordinary path turns its joints slower than this anyway
        self.path_joint_speed = np.minimum(self.joint_speed, self.PATH_JOINT_SPEED)

    @property
    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The arm's joint targets' limits (0.02 rad inside its ranges and planning limits)."""
        return self._q_lo, self._q_hi

    @property
    def carrying(self) -> str | None:
        """The object that must stay in the hand: the drop monitor's, and (a friction grasp) the
        slip monitor's, which measures from the hold the object has when it is set."""
        return self._carrying

    @carrying.setter
    def carrying(self, obj: str | None) -> None:
        self._carrying = obj
        self._slip = None
        if obj is not None and not _grasp.weld_active(self.k, obj):
            self._slip = _grasp.SlipWatch(self.k, self.k.km.objects[obj].body)

    def sync_check_model(self) -> None:
        """Bring the check copy's fixtures to where the live model has them: each reset moves
        them (the per-episode layout jitter, up to 2 cm), and a copy made at an earlier episode
        would check plans against fixtures that are no longer there."""
        live, m = self.k.model, self._check_model
        m.body_pos[:] = live.body_pos
        m.body_quat[:] = live.body_quat
        held = self.k.grasped
        if held is not None and not _grasp.weld_active(self.k, held):
            # a friction grasp holds the object where it now is in the hand, not where it was
            # taken: the checks carry it there
            _grasp.record_hold(self.k, held, self.k.km.objects[held].body)

    # -- monitors --------------------------------------------------------------------------
    _BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def _check(self) -> MotionFailure | None:
        # runs every monitor_seconds of simulated time, so a few microseconds matter: the robot /
        # fixture test is one lookup in _geom_kind per side of each contact, and a contact's
        # distance and force are read only where that test hits
        d = self._data
        if self._warnings[self._BADQACC] > 0 or not np.isfinite(self._qacc).all():
            return MotionFailure(Violation.SIM_UNSTABLE, "simulation became unstable")
        if d.ncon:
            contact = d.contact
            g1, g2 = contact.geom1, contact.geom2
            hit = (self._geom_kind[g1] | self._geom_kind[g2]) == _ROBOT_FIXTURE
            if hit.any():
                dist = contact.dist
                force = np.zeros(6)
                for i in np.flatnonzero(hit):
                    fixture_geom = int(g2[i] if self._fixture[g2[i]] else g1[i])
                    if fixture_geom in self.allowed_geoms:
                        continue
                    # MuJoCo's soft contacts barely penetrate: judge a collision by its force;
                    # the action's own fixture (the fridge while opening the fridge) may be
                    # brushed, only a hard knock counts
                    limit = self.cfg.collision_force
                    if fixture_geom in self.target_geoms:
                        limit *= self.cfg.target_force_factor
                    mujoco.mj_contactForce(self.k.model, d, int(i), force)
                    if force[0] > limit or dist[i] < -self.cfg.collision_depth:
                        m = self.k.model
                        return MotionFailure(
                            Violation.COLLISION,
                            f"{m.geom(int(g1[i])).name} hit {m.geom(int(g2[i])).name} ({force[0]:.0f} N)",
                        )
        if self._carrying is not None:
            from uamcts.sim.predicates import held_object

            if held_object(self.k) != self._carrying:
                return MotionFailure(Violation.DROP, f"lost the grasp on the {self._carrying}")
            if self._slip is not None:
                slipped = self._slip.check()
                if slipped is not None:
                    return MotionFailure(Violation.SLIP, f"the {self._carrying} slipped in the hand "
                                         f"({100 * slipped[0]:.1f} cm, {slipped[1]:.2f} rad)")
        return None

    def _step(self, n: int) -> MotionFailure | None:
        # the inner loop of every motion (a Table I runs some 10^7 of these steps): names looked
        # up once per call, the time budget as a step count (see _timeout_step)
        every, update_every = self.monitor_every, self.state_update_every
        apply, states, kitchen = self.k.servo.apply, self.k.states, self.k
        model, data, step, clock = self.k.model, self.k.data, mujoco.mj_step, time.perf_counter
        timeout = self._timeout_step()
        hooks = self.substep_hooks
        for _ in range(n):
            apply()
            t0 = clock()
            step(model, data)
            self.physics_seconds += clock() - t0
            self.steps += 1
            steps = self.steps
            if steps % update_every == 0:
                states.update(kitchen)
            # counted on the primitive's step total: motions call _step(1) once per step
            fail = self._check() if steps % every == 0 else None
            if fail is None and steps >= timeout:
                fail = MotionFailure(Violation.TIMEOUT, "primitive exceeded its time budget")
            if hooks:  # observers see every step, the failing one included
                for hook in hooks:
                    hook(steps)
            if fail:
                return fail
        return None

    def _timeout_step(self) -> int:
        """The first step count whose simulated time exceeds the primitive's budget: the same
        test as ``steps * dt > max_primitive_seconds``, worked out once for the step loop."""
        key = (self.cfg.max_primitive_seconds, self.dt)
        if self._timeout_key != key:
            budget, dt = key
            s = max(0, int(budget / dt) - 2)
            while not s * dt > budget:
                s += 1
            self._timeout_key, self._timeout_steps = key, s
        return self._timeout_steps

    def wait(self, seconds: float) -> MotionFailure | None:
        return self._step(max(1, int(seconds / self.dt)))

    # -- the hand --------------------------------------------------------------------------
    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        d, sid = self.k.data, self.k.km.robot.grip_site
        return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()

    def plan_path(self, waypoints: list[tuple[np.ndarray, np.ndarray]],
                  start_q: np.ndarray | None = None, check: bool = False) -> list[np.ndarray] | MotionFailure:
        """Joint waypoints for straight Cartesian segments through ``waypoints`` (pos, R),
        starting from ``start_q`` (default: the arm's present target)."""
        cfg = self.cfg
        start = self.k.servo.arm_target if start_q is None else np.asarray(start_q, float)
        pos, rot = self.ik.forward(start)
        self.ik.sync(start)
        qs: list[np.ndarray] = []
        for target_pos, target_rot in waypoints:
            dist = float(np.linalg.norm(target_pos - pos))
            ang = _rot_angle(rot, target_rot)
            n = max(1, int(math.ceil(max(dist / cfg.ik_step, ang / 0.15))))
            for i in range(1, n + 1):
                t = i / n
                p = pos + t * (target_pos - pos)
                R = _slerp_matrix(rot, target_rot, t)
                final = i == n
                res = self.ik.solve(p, R, max_iters=cfg.ik_max_iters if final else 8)
                if final and (res.position_error > cfg.ik_position_tol or res.orientation_error > cfg.ik_orientation_tol):
                    return MotionFailure(
                        Violation.UNREACHABLE,
                        f"IK residual {res.position_error * 100:.1f} cm / {res.orientation_error:.2f} rad "
                        f"at {np.round(target_pos, 3).tolist()}",
                    )
                prev = qs[-1] if qs else start
                if check and self._piece_collides(prev, res.q):
                    return MotionFailure(Violation.COLLISION, f"planned path at {np.round(p, 3).tolist()} meets "
                                                              f"{self.last_blocker_kind} ({self.last_blocker})")
                qs.append(res.q)
            pos, rot = target_pos, target_rot
        return qs

    # joint-space spacing of the poses checked along a planned piece: close to joint limits one
    # 2.5 cm Cartesian step can turn the shoulder and the upper arm by 0.1 rad in opposite ways
    # (measured, reaching deep into the cabinet), and the links sweep between the checked ends
    CHECK_JOINT_STEP = 0.05  # rad
    PATH_JOINT_SPEED = 0.6  # rad/s, see path_joint_speed

    def _piece_collides(self, q_from: np.ndarray, q_to: np.ndarray) -> bool:
        """``q_to`` and the poses between it and ``q_from`` (the straight joint-space piece the
        servo follows) checked against the fixtures."""
        n = int(math.ceil(float(np.max(np.abs(q_to - q_from))) / self.CHECK_JOINT_STEP))
        return any(self.pose_collides(q_from + t * (q_to - q_from)) for t in np.linspace(0, 1, max(n, 1) + 1)[1:])

    def follow(self, qs: list[np.ndarray], speed: float | None = None, until=None) -> MotionFailure | None:
        """Track joint waypoints; the duration of each piece follows the hand speed. ``until()``
        (checked with the monitors) ends the path early where it holds: the arm stays there."""
        speed = speed or self.cfg.hand_speed
        servo = self.k.servo
        seconds_per_piece = self.cfg.ik_step / speed
        steps = max(2, int(seconds_per_piece / self.dt))
        start = servo.arm_target.copy()
        for q in qs:
            q = self._clip(q)
            # joint-space speed limit too, so large wrist turns are not whipped, and a path that
            # swings the arm round (near a joint limit) is followed slowly enough to stay on it
            n = max(steps, int(np.max(np.abs(q - start) / self.path_joint_speed) / self.dt))
            servo.arm_velocity = (q - start) / (n * self.dt)
            for j in range(1, n + 1):
                servo.arm_target = start + (j / n) * (q - start)
                fail = self._step(1)
                if fail:
                    servo.arm_velocity[:] = 0
                    return fail
                if until is not None and self.steps % self.monitor_every == 0 and until():
                    # stop where the arm is, not where its target has run ahead to (the servo
                    # lags about a centimetre: going on there pushed a mug 2 cm up the fingers)
                    servo.arm_target = self.k.data.qpos[self.k.km.robot.arm_qpos].copy()
                    servo.arm_velocity[:] = 0
                    return None
            start = q
        servo.arm_velocity[:] = 0
        return None

    def settle(self, target_pos: np.ndarray | None = None) -> MotionFailure | None:  # noqa: C901
        """Wait for the arm to reach its target (tracking lag), up to ``settle_timeout``."""
        cfg = self.cfg
        limit = int(cfg.settle_timeout / self.dt)
        r = self.k.km.robot
        for i in range(0, limit, 10):
            fail = self._step(10)
            if fail:
                return fail
            err = np.abs(self.k.data.qpos[r.arm_qpos] - self.k.servo.arm_target)
            # ~1 cm at the hand: PD tracking leaves a small steady error; the torque-limited wrist
            # joints sag further under a held object's weight (not in the gravity compensation)
            if err[:4].max() < 0.03 and err[4:].max() < (0.1 if self.k.grasped else 0.03):
                return None
        if target_pos is not None:
            pos, _ = self.hand_pose()
            if np.linalg.norm(pos - target_pos) <= cfg.settle_position_tol:
                return None
        return MotionFailure(Violation.TIMEOUT, "arm did not reach its target")

    def move_hand(self, waypoints, speed: float | None = None) -> MotionFailure | None:
        qs = self.plan_path(waypoints)
        if isinstance(qs, MotionFailure):
            return qs
        fail = self.follow(qs, speed)
        if fail:
            return fail
        return self.settle(waypoints[-1][0])

    def _clip(self, q: np.ndarray) -> np.ndarray:
        """Joint targets kept 2 cm-rad inside the limits: MuJoCo's limits are soft, a target on
        the limit is never reached and the settle check would wait for ever."""
        return np.clip(q, self._q_lo, self._q_hi)

    def move_joints(self, q_target: np.ndarray, seconds: float = 1.2) -> MotionFailure | None:
        servo = self.k.servo
        start = servo.arm_target.copy()
        delta = self._clip(np.asarray(q_target, float)) - start
        # smoothstep peaks at 1.5x the mean speed: keep every joint under its feasible speed
        speed = self.carry_joint_speed if self.k.grasped is not None else self.joint_speed
        if self.joint_path_clearance(start, start + delta) < self.CAREFUL_CLEARANCE:
            # near a fixture the way is taken at a Cartesian path's pace, where the lag stays
            # under the plan's clearance (see path_joint_speed)
            speed = np.minimum(speed, self.path_joint_speed)
        seconds = max(seconds, 1.5 * float(np.max(np.abs(delta) / speed)))
        n = max(2, int(seconds / self.dt))
        for j in range(1, n + 1):
            s = j / n
            servo.arm_velocity = delta * (6 * s * (1 - s)) / (n * self.dt)
            s = s * s * (3 - 2 * s)  # smoothstep: gentle start and stop
            servo.arm_target = start + s * delta
            fail = self._step(1)
            if fail:
                servo.arm_velocity[:] = 0
                return fail
        servo.arm_velocity[:] = 0
        return self.settle()

    def seeds(self) -> list[np.ndarray]:
        """IK seeds: where the arm is, home, frontal postures, and home with the shoulder turned
        either way (elbow out to one side or the other)."""
        home = np.array(self.k.robot_spec.home, float)
        out = [self.k.servo.arm_target.copy(), home]
        for front in self.k.robot_spec.front_seeds:
            out.append(np.array(front, float))
        for turn in (-0.6, 0.6):
            q = home.copy()
            q[0] += turn
            if len(q) > 2:
                q[2] -= turn
            out.append(q)
        return out

    RESTART_SEEDS = 48  # random IK starts tried when no posture seed gives a clear way

    def restart_seeds(self) -> list[np.ndarray]:
        """Random arm configurations inside the joint limits (continuous joints within half a
        turn), the same list every call: a fallback when the posture seeds fail."""
        if self._restart_seeds is None:
            rng = np.random.default_rng(0)
            lo, hi = np.maximum(self._q_lo, -math.pi), np.minimum(self._q_hi, math.pi)
            self._restart_seeds = [rng.uniform(lo, hi) for _ in range(self.RESTART_SEEDS)]
        return self._restart_seeds

    # -- collision checks on a scratch copy of the state -----------------------------------
    def _scratch_contacts(self, q: np.ndarray, held_margin: float, base: Pose2D | None = None):
        """Contacts of the arm at ``q`` (the base at ``base``, else where it stands; the rest of
        the world as it is now) on the scratch copy: (geom1, geom2, dist, moving), ``moving``
        marking the robot's geoms and what it holds."""
        m, s = self._check_model, self._scratch
        s.qpos[:] = self.k.data.qpos
        s.qpos[self.k.km.robot.arm_qpos] = q
        if base is not None:
            s.qpos[self.k.km.robot.base_qpos] = self.k.base_qpos(base.x, base.y, base.yaw)
        mujoco.mj_kinematics(m, s)
        moving = self._robot
        held = self.k.grasped
        if held is not None:
            # a welded object travels with the hand: put it where the weld holds it, and check it too
            eq = self.k.km.grasp_welds[held]
            hand = int(m.eq_obj1id[eq])
            oi = self.k.km.objects[held]
            # the weld's relative pose is set on the live model when the grasp closes (not on
            # this copy, whose weld still holds the pose compiled with the object parked far
            # away: until this was read from the live model the held object was checked there,
            # and a carried pan swung into the faucet's spout on a way "planned clear" of it)
            live = self.k.model.eq_data[eq]
            rel_pos, rel_quat = live[3:6], live[6:10]
            pos = np.zeros(3)
            mujoco.mju_rotVecQuat(pos, rel_pos, s.xquat[hand])
            quat = np.zeros(4)
            mujoco.mju_mulQuat(quat, s.xquat[hand], rel_quat)
            s.qpos[oi.qpos : oi.qpos + 3] = s.xpos[hand] + pos
            s.qpos[oi.qpos + 3 : oi.qpos + 7] = quat
            mujoco.mj_kinematics(m, s)
            moving = self._robot.copy()
            moving[oi.geoms] = True
            # the held object keeps the same clearance as the robot's own geoms: it is carried
            # as rigidly as the hand (the weld), and a swinging pan grazes a faucet just as a link
            m.geom_margin[oi.geoms] = held_margin
            try:
                mujoco.mj_collision(m, s)
            finally:
                m.geom_margin[oi.geoms] = 0.0
        else:
            mujoco.mj_collision(m, s)
        n = s.ncon
        return s.contact.geom1[:n], s.contact.geom2[:n], s.contact.dist[:n], moving

    def _fixture_hits(self, g1, g2, moving):
        """Indices of the contacts between ``moving`` geoms and fixtures they may not touch, with
        the fixture geom of each."""
        hit = (moving[g1] & self._fixture[g2]) | (moving[g2] & self._fixture[g1])
        for i in np.flatnonzero(hit):
            fixture_geom = int(g2[i] if self._fixture[g2[i]] else g1[i])
            if fixture_geom not in self.allowed_geoms:
                yield int(i), fixture_geom

    def pose_collides(self, q: np.ndarray) -> bool:
        """Would the arm at ``q`` (the rest of the world as it is now) press into a fixture?"""
        g1, g2, dist, moving = self._scratch_contacts(q, self.plan_clearance + 0.01)
        if not len(g1):
            return False
        m = self._check_model
        selfhit = self._robot[g1] & self._robot[g2] & (dist < self.SELF_CLEARANCE)
        if np.any(selfhit):
            i = int(np.flatnonzero(selfhit)[0])
            self.last_blocker = f"{m.geom(int(g1[i])).name} / {m.geom(int(g2[i])).name}"
            self.last_blocker_kind = "itself"
            return True
        close = dist < self.plan_clearance
        for i, fixture_geom in self._fixture_hits(g1, g2, moving):
            if close[i]:
                other = int(g1[i] if fixture_geom == int(g2[i]) else g2[i])
                self.last_blocker = f"{m.geom(fixture_geom).name} / {m.geom(other).name}"
                self.last_blocker_kind = "a fixture"
                return True
        obstacles = self._object_obstacles
        if obstacles is not None:
            near = dist < self.OBJECT_CLEARANCE
            hit = near & ((self._robot[g1] & obstacles[g2]) | (self._robot[g2] & obstacles[g1]))
            if np.any(hit):
                i = int(np.flatnonzero(hit)[0])
                obj, link = (int(g2[i]), int(g1[i])) if obstacles[g2[i]] else (int(g1[i]), int(g2[i]))
                self.last_blocker = f"{m.geom(obj).name} / {m.geom(link).name}"
                self.last_blocker_kind = "an object"
                return True
        return False

    def held_collides(self, q: np.ndarray, base: Pose2D, clearance: float | None = None) -> bool:
        """Would the held object, the arm at ``q`` and the base at ``base``, come nearer a
        fixture than ``clearance`` (default: the plan clearance)? (The robot's own way is
        checked elsewhere: the base's paths when the layout is resolved, the arm's poses by
        :meth:`pose_collides`.)"""
        held = self.k.grasped
        if held is None:
            return False
        clearance = self.plan_clearance if clearance is None else clearance
        g1, g2, dist, moving = self._scratch_contacts(q, clearance + 0.01, base)
        geoms = np.zeros(len(moving), dtype=bool)
        geoms[self.k.km.objects[held].geoms] = True
        close = dist < clearance
        for i, fixture_geom in self._fixture_hits(g1, g2, geoms):
            if close[i]:
                m = self._check_model
                other = int(g1[i] if fixture_geom == int(g2[i]) else g2[i])
                self.last_blocker = f"{m.geom(fixture_geom).name} / {m.geom(other).name}"
                self.last_blocker_kind = "a fixture"
                return True
        return False

    # a free-space move (move_joints) whose way passes nearer a fixture than this is slowed to
    # PATH_JOINT_SPEED: at full speed the servo lags 1.5 cm at the wrist (measured: a way planned
    # 14.5 mm from the faucet's spout met it)
    CAREFUL_CLEARANCE = 0.02
    # clearances are measured up to this (the check model's margin on the robot's geoms)
    CLEARANCE_HORIZON = ROOMY_CLEARANCE + 0.01

    def pose_clearance(self, q: np.ndarray) -> float:
        """Distance from the arm at ``q`` (and what it holds) to the nearest fixture it may not
        touch, in metres, up to ``CLEARANCE_HORIZON``."""
        g1, g2, dist, moving = self._scratch_contacts(q, self.CLEARANCE_HORIZON)
        out = self.CLEARANCE_HORIZON
        for i, _ in self._fixture_hits(g1, g2, moving):
            out = min(out, float(dist[i]))
        return out

    def joint_path_clearance(self, q_from, q_to, samples: int = 20) -> float:
        """The least ``pose_clearance`` along the straight joint-space way (``samples`` poses)."""
        q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
        return min(self.pose_clearance(q_from + t * (q_to - q_from)) for t in np.linspace(0, 1, samples)[1:])

    @contextlib.contextmanager
    def roomy(self, enabled: bool = True):
        """Plan with ``ROOMY_CLEARANCE`` inside the block (unchanged if not ``enabled``): a skill
        tries its grasps or spots with it first and takes the tight ones only where none plans
        roomily."""
        saved = self.plan_clearance
        if enabled:
            self.plan_clearance = self.ROOMY_CLEARANCE
        try:
            yield
        finally:
            self.plan_clearance = saved

    # how far a planned pose keeps the robot from loose objects inside ``clear_of_objects``: less
    # than from fixtures, since a nudged object gives way; measured, the hand coming down on a
    # bowl's rim beside a cup stood on the cup (32 N) 2 cm above its grasp, and fingers carrying
    # the knife over the counter pressed on the loaf; both stalled ("arm did not reach its target")
    OBJECT_CLEARANCE = 0.005

    @contextlib.contextmanager
    def clear_of_objects(self, enabled: bool = True, touchable: tuple[str, ...] = ()):
        """Inside the block, planned poses also keep the robot's geoms ``OBJECT_CLEARANCE`` from
        every loose object but ``touchable`` (the one being grasped) and what the hand holds
        (unchanged if not ``enabled``). Skills try their grasps or spots this way first and fall
        back to fixtures only where nothing plans: objects are where a hand may have to brush."""
        saved = self._object_obstacles
        if enabled:
            mask = np.zeros(self.k.model.ngeom, dtype=bool)
            skip = set(touchable) | ({self.k.grasped} if self.k.grasped is not None else set())
            for name, geoms in self._object_geoms.items():
                if name not in skip:
                    mask[geoms] = True
            self._object_obstacles = mask
        try:
            yield
        finally:
            self._object_obstacles = saved

    def joint_path_collides(self, q_from, q_to, samples: int = 20) -> bool:
        q_from, q_to = np.asarray(q_from, float), np.asarray(q_to, float)
        return any(self.pose_collides(q_from + t * (q_to - q_from)) for t in np.linspace(0, 1, samples)[1:])

    def solve_pose(self, pos, R, check_path: bool = True) -> np.ndarray | MotionFailure:
        start = self.k.servo.arm_target.copy()
        accept = (lambda q: not self.joint_path_collides(start, q)) if check_path else None
        res = self.ik.solve_from_seeds(pos, R, self.seeds(), max_iters=self.cfg.ik_max_iters, accept=accept)
        if res.position_error > self.cfg.ik_position_tol or res.orientation_error > self.cfg.ik_orientation_tol:
            return MotionFailure(
                Violation.UNREACHABLE,
                f"IK residual {res.position_error * 100:.1f} cm / {res.orientation_error:.2f} rad "
                f"at {np.round(pos, 3).tolist()}",
            )
        return res.q

    def move_to_pose(self, pos, R, seconds: float | None = None, q=None) -> MotionFailure | None:
        """Free-space move: IK from several seeds (or the given solution ``q``), then a smooth
        joint-space motion."""
        if q is None:
            q = self.solve_pose(pos, R)
            if isinstance(q, MotionFailure):
                return q
        return self.move_joints(q, seconds or 0.6)

    # the arm counts as tucked and still (nothing for home() to do before the base drives) within
    # these of the home posture, in rad and rad/s
    TUCKED_TOLERANCE = 0.02
    STILL_SPEED = 0.05

    def tucked(self) -> bool:
        """Whether the arm's target is home and the arm is there, at rest: a navigation then
        has nothing to tuck."""
        q_home = self._clip(np.array(self.k.robot_spec.home, float))
        r, servo = self.k.km.robot, self.k.servo
        if np.max(np.abs(servo.arm_target - q_home)) > 1e-9:
            return False
        d = self.k.data
        return (np.max(np.abs(d.qpos[r.arm_qpos] - q_home)) < self.TUCKED_TOLERANCE
                and np.max(np.abs(d.qvel[r.arm_dof])) < self.STILL_SPEED)

    def home(self) -> MotionFailure | None:
        """Back to the tucked home posture. If the straight joint-space way there would sweep
        through a fixture (an open door swings away at a touch, so force alone would not tell),
        the hand first backs out towards the robot and up."""
        q_home = np.array(self.k.robot_spec.home, float)
        if self.joint_path_collides(self.k.servo.arm_target, q_home, samples=10):
            pos, R = self.hand_pose()
            yaw = self.k.base_pose().yaw
            back = -np.array([math.cos(yaw), math.sin(yaw), 0.0])
            for dist, up in ((0.15, 0.05), (0.3, 0.1), (0.25, 0.2), (0.0, 0.3), (0.1, 0.4)):
                qs = self.plan_path([(pos + back * dist + np.array([0, 0, up]), R)])
                if isinstance(qs, MotionFailure) or self.joint_path_collides(qs[-1], q_home, samples=10):
                    continue
                fail = self.follow(qs)
                if fail:
                    return fail
                break
        return self.move_joints(q_home, seconds=1.0)

    # -- the gripper -----------------------------------------------------------------------
    def gripper(self, closed: bool, seconds: float = 0.35, opening: float = 1.0) -> MotionFailure | None:
        """Close, or open (``opening``: the fraction of the full opening), and wait."""
        self.k.servo.gripper_closed = closed
        self.k.servo.gripper_opening = float(opening)
        if not closed and self.k.servo.squeeze is not None:
            self.k.servo.set_squeeze(None)
        return self.wait(seconds)

    # -- the base --------------------------------------------------------------------------
    def move_base(self, path: list[Pose2D]) -> MotionFailure | None:
        """Drive the base through planar poses (straight segments, turning on the way)."""
        k, cfg = self.k, self.cfg
        current = k.base_pose()
        for goal in path:
            dist = math.hypot(goal.x - current.x, goal.y - current.y)
            dyaw = wrap_angle(goal.yaw - current.yaw)
            seconds = max(dist / cfg.base_speed, abs(dyaw) / cfg.base_turn_speed, 0.05)
            n = max(2, int(seconds / self.dt))
            for j in range(1, n + 1):
                s = j / n
                s = s * s * (3 - 2 * s)
                k.servo.base_target = k.base_qpos(current.x + s * (goal.x - current.x),
                                                  current.y + s * (goal.y - current.y), current.yaw + s * dyaw)
                fail = self._step(1)
                if fail:
                    return fail
            current = goal
        # converge on the final pose
        for _ in range(0, int(1.0 / self.dt), 10):
            fail = self._step(10)
            if fail:
                return fail
            b = k.base_pose()
            g = path[-1]
            if math.hypot(b.x - g.x, b.y - g.y) < cfg.base_settle_tol / 3 and abs(wrap_angle(b.yaw - g.yaw)) < cfg.base_settle_tol:
                return None
        b = k.base_pose()
        g = path[-1]
        if math.hypot(b.x - g.x, b.y - g.y) < cfg.base_settle_tol and abs(wrap_angle(b.yaw - g.yaw)) < 3 * cfg.base_settle_tol:
            return None
        return MotionFailure(Violation.TIMEOUT, "base did not reach the station")
