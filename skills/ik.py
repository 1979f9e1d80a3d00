"""Arm inverse kinematics with mink on a robot-only copy of the model.

The IK model holds just the robot (arm, mobile base, torso, gripper): its solve does not depend
on how many objects the kitchen holds. Arm-only IK: a DampingTask with a large cost freezes the
base, torso and gripper dofs, so once navigation is done only the arm moves (whole-body IK drives
the base into counters). The base and torso values are copied from the simulation before each
solve, so targets are world-frame poses.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mink
import mujoco
import numpy as np
import qpsolvers
from quadprog import solve_qp

import uamcts.sim._robosuite  # noqa: F401
from robosuite.models import MujocoWorldBase

from uamcts.sim.robots import build_robot_model
from uamcts.skills import ik_kernels


@dataclass
class IKResult:
    q: np.ndarray  # arm joint values
    position_error: float
    orientation_error: float
    iterations: int


class _FrameTask(mink.FrameTask):
    """mink's FrameTask for a site, its error and Jacobian computed by ``ik_kernels`` (mink's
    arithmetic without its Lie-group objects: the same numbers), and what a solve iteration
    would compute twice kept: the error at the configuration it was last computed at (the
    convergence check after integrating, then the QP objective ask for it at the same
    configuration), the site's pose there, and the target's inverse while the target stands."""

    def __init__(self, model, site_name: str, **costs):
        super().__init__(site_name, "site", **costs)
        self._site = int(model.site(site_name).id)
        self._target: tuple[np.ndarray, np.ndarray] | None = None
        self._target_inverse: tuple[np.ndarray, np.ndarray] | None = None
        self._key: bytes | None = None
        self._frame: tuple[np.ndarray, np.ndarray] | None = None
        self._error: np.ndarray | None = None

    def set_target(self, transform_target_to_world) -> None:
        super().set_target(transform_target_to_world)
        wxyz_xyz = self.transform_target_to_world.wxyz_xyz
        self._target = (wxyz_xyz[:4], wxyz_xyz[4:])
        self._target_inverse = ik_kernels.pose_inverse(*self._target)
        self._key = None

    def _at(self, configuration) -> None:
        key = configuration.q.tobytes()
        if key != self._key:
            d = configuration.data
            xmat = d.site_xmat[self._site]
            self._frame = (ik_kernels.quat_from_matrix(xmat.reshape(3, 3)), d.site_xpos[self._site].copy())
            self._error = None
            self._key = key

    def compute_error(self, configuration) -> np.ndarray:
        if self._target is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        self._at(configuration)
        if self._error is None:
            # target minus frame (mink's rminus): log(T_frame^-1 T_target)
            self._error = ik_kernels.se3_log(*ik_kernels.pose_multiply(
                *ik_kernels.pose_inverse(*self._frame), *self._target))
        return self._error.copy()

    def compute_jacobian(self, configuration) -> np.ndarray:
        if self._target is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        self._at(configuration)
        model, d = configuration.model, configuration.data
        jac = np.empty((6, model.nv))
        mujoco.mj_jacSite(model, d, jac[:3], jac[3:], self._site)
        jac = ik_kernels.body_jacobian_adjoint(d.site_xmat[self._site]) @ jac
        t_tb = ik_kernels.pose_multiply(*self._target_inverse, *self._frame)
        return -ik_kernels.se3_jlog(*t_tb) @ jac


class _DampingTask(mink.DampingTask):
    """mink's DampingTask, whose QP objective does not depend on the configuration (gain 0,
    identity Jacobian): computed once instead of on every iteration."""

    def __init__(self, model, cost):
        super().__init__(model, cost)
        self._objective = None

    def compute_qp_objective(self, configuration):
        if self._objective is None:
            self._objective = super().compute_qp_objective(configuration)
        return self._objective


class _PostureTask(mink.PostureTask):
    """mink's PostureTask, its constant parts (the weighted identity Jacobian and its Gram
    matrix) worked out once; the objective is mink's formula, to the bit. The Jacobian is
    mink's constant -I, and ArmIK never changes the cost after building the task."""

    def __init__(self, model, cost):
        super().__init__(model, cost=cost)
        self._weight = np.diag(self.cost)
        self._weighted_jacobian: np.ndarray | None = None

    def compute_qp_objective(self, configuration):
        if self._weighted_jacobian is None:
            self._weighted_jacobian = self._weight @ self.compute_jacobian(configuration)
            self._gram = self._weighted_jacobian.T @ self._weighted_jacobian
            self._eye = np.eye(configuration.model.nv)
        weighted_error = self._weight @ (-self.gain * self.compute_error(configuration))
        mu = self.lm_damping * weighted_error @ weighted_error
        return mink.tasks.Objective(self._gram + mu * self._eye,
                                    -weighted_error.T @ self._weighted_jacobian)


class IKInfeasible(mink.MinkError):
    """The IK quadratic program has no solution: the joint limits and the step cannot all hold
    (the arm pushed past a limit, a target beyond them). The target is out of reach from here;
    nothing numerical went wrong, so the executor calls it ``unreachable``, not ``sim_unstable``."""


def _solve_qp(problem_p, problem_q, g, h) -> np.ndarray:
    """qpsolvers' quadprog call (solve_problem -> quadprog_solve_problem) less its checks and
    bookkeeping: the same arrays to quadprog.solve_qp, so the same step. A QP without solution
    raises IKInfeasible (a mink.MinkError, as mink's solve_ik raises)."""
    try:
        if g is None:
            return solve_qp(problem_p, -problem_q, None, None, 0)[0]
        return solve_qp(problem_p, -problem_q, -g.T, -h, 0)[0]
    except ValueError as error:
        message = str(error)
        if "matrix G is not positive definite" in message:
            raise qpsolvers.ProblemError("matrix P is not positive definite") from error
        if "no solution" not in message:
            warnings.warn(f"quadprog raised a ValueError: {message}")
        raise IKInfeasible("the IK quadratic program has no solution") from error


class ArmIK:
    def __init__(self, kitchen, solver: str = "quadprog"):
        self.kitchen = kitchen
        world = MujocoWorldBase()
        world.merge(build_robot_model(kitchen.config.robot))
        self.model = world.get_model(mode="mujoco")
        m = self.model
        names = [m.joint(j).name for j in range(m.njnt)]
        arm_joints = [j for j, n in enumerate(names) if n.startswith("robot0_")]
        for index, low, high in kitchen.robot_spec.planning_limits:
            m.jnt_range[arm_joints[index]] = (low, high)
            m.jnt_limited[arm_joints[index]] = 1
        self.config = mink.Configuration(m)
        self.arm = m.jnt_qposadr[arm_joints].copy()
        # the body each arm joint moves, shoulder to wrist (link names differ between arms)
        self.arm_bodies = m.jnt_bodyid[arm_joints].copy()
        self.arm_dof = m.jnt_dofadr[arm_joints].copy()
        self.base = np.array([m.jnt_qposadr[names.index(f"mobilebase0_joint_mobile_{k}")] for k in ("forward", "side", "yaw")])
        self.torso = m.jnt_qposadr[names.index("mobilebase0_joint_torso_height")]
        site_names = [m.site(s).name for s in range(m.nsite)]
        self.site = next(n for n in site_names if n.startswith("gripper0") and n.endswith("grip_site"))
        self.task = _FrameTask(m, self.site, position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        cost = np.full(m.nv, 1e4)
        cost[self.arm_dof] = 0.0
        self.damping = _DampingTask(m, cost)
        self.posture = _PostureTask(m, cost=1e-3)
        self.limits = [mink.ConfigurationLimit(m)]
        self.solver = solver
        self.closing_axis_site = self._closing_axis()

    def _closing_axis(self) -> np.ndarray:
        """Unit vector, in the grip-site frame, along which the finger pads close."""
        import mujoco

        m = self.model
        d = mujoco.MjData(m)
        fingers = [m.joint(j).name for j in range(m.njnt) if m.joint(j).name.startswith("gripper0")]
        for j in fingers:
            lo, hi = m.jnt_range[m.joint(j).id]
            d.qpos[m.jnt_qposadr[m.joint(j).id]] = hi if abs(hi) > abs(lo) else lo
        mujoco.mj_kinematics(m, d)
        bodies = [m.body(b).name for b in range(m.nbody)]
        pads = [b for b in bodies if b.startswith("gripper0") and "finger" in b and "tip" not in b]
        if len(pads) < 2:
            return np.array([0.0, 1.0, 0.0])
        p1 = d.xpos[m.body(pads[0]).id]
        p2 = d.xpos[m.body(pads[-1]).id]
        sid = m.site(self.site).id
        R = d.site_xmat[sid].reshape(3, 3)
        v = R.T @ (p1 - p2)
        v[2] = 0.0
        n = np.linalg.norm(v)
        return v / n if n > 1e-6 else np.array([0.0, 1.0, 0.0])

    def sync(self, arm_q: np.ndarray | None = None) -> None:
        """Copy base, torso and (unless given) arm values from the simulation."""
        k = self.kitchen
        r = k.km.robot
        q = self.config.q.copy()
        q[self.base] = k.data.qpos[r.base_qpos]
        q[self.torso] = k.data.qpos[r.torso_qpos]
        q[self.arm] = k.data.qpos[r.arm_qpos] if arm_q is None else arm_q
        self.config.update(q)
        self.posture.set_target(q)

    def solve(self, position, rotation: np.ndarray, max_iters: int = 40,
              pos_tol: float = 1e-3, rot_tol: float = 1e-2, dt: float = 0.1) -> IKResult:
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), np.asarray(position))
        self.task.set_target(target)
        it = 0
        err = self.task.compute_error(self.config)
        tasks = (self.task, self.damping, self.posture)
        while it < max_iters and (np.linalg.norm(err[:3]) > pos_tol or np.linalg.norm(err[3:]) > rot_tol):
            # mink.solve_ik less its check_limits(): a Python loop over every joint of the
            # model on each iteration, which only logs a warning here; the ConfigurationLimit
            # in the QP keeps the solution inside the limits
            if self.solver == "quadprog":
                dq = self._quadprog_step(tasks, dt)
            else:  # another qpsolvers backend: mink's own problem
                problem = mink.build_ik(self.config, list(tasks), dt, 1e-3, self.limits)
                dq = qpsolvers.solve_problem(problem, solver=self.solver).x
                if dq is None:
                    raise IKInfeasible("the IK quadratic program has no solution")
            v = dq / dt
            self.config.integrate_inplace(v, dt)
            err = self.task.compute_error(self.config)
            it += 1
        return IKResult(self.config.q[self.arm].copy(), float(np.linalg.norm(err[:3])),
                        float(np.linalg.norm(err[3:])), it)

    def _quadprog_step(self, tasks, dt: float) -> np.ndarray:
        """One IK step as mink.build_ik and qpsolvers would compute it with quadprog (the
        objectives summed and the limits stacked in build_ik's order, the same arrays handed to
        quadprog.solve_qp), without building a qpsolvers.Problem."""
        cfg = self.config
        nv = cfg.model.nv
        qp_p = np.eye(nv) * 1e-3
        qp_q = np.zeros(nv)
        for task in tasks:
            h_task, c_task = task.compute_qp_objective(cfg)
            qp_p += h_task
            qp_q += c_task
        limits = [c for c in (lim.compute_qp_inequalities(cfg, dt) for lim in self.limits)
                  if not c.inactive]
        if not limits:
            return _solve_qp(qp_p, qp_q, None, None)
        return _solve_qp(qp_p, qp_q, np.vstack([c.G for c in limits]), np.hstack([c.h for c in limits]))

    def solve_from_seeds(self, position, rotation, seeds, max_iters: int = 60,
                         pos_tol: float = 1e-3, rot_tol: float = 1e-2, accept=None) -> IKResult:
        """Solve from every seed; of the converged solutions, the one nearest the first seed (the
        current configuration) that ``accept(q)`` allows (a collision check) wins. Free-space
        moves use this: a warm start alone can land in a flipped solution (shoulder turned half a
        revolution), stall in a joint limit, or swing the forearm through an open door."""
        results: list[tuple[float, IKResult]] = []
        start = np.asarray(seeds[0], float)
        for seed in seeds:
            self.sync(np.asarray(seed, float))
            r = self.solve(position, rotation, max_iters, pos_tol, rot_tol)
            converged = r.position_error <= 5 * pos_tol and r.orientation_error <= 5 * rot_tol
            # converged solutions are ranked by joint distance; unconverged ones only by error
            cost = float(np.abs(r.q - start).sum()) if converged else 1e3 + r.position_error + 0.1 * r.orientation_error
            results.append((cost, r))
        results.sort(key=lambda t: t[0])
        if accept is not None:
            for cost, r in results:
                if cost < 1e3 and accept(r.q):
                    return r
        return results[0][1]

    def solve_all(self, position, rotation, seeds, max_iters: int = 60, pos_tol: float = 1e-3,
                  rot_tol: float = 1e-2) -> list[IKResult]:
        """Every distinct converged solution over the seeds, nearest the first seed first."""
        start = np.asarray(seeds[0], float)
        out: list[IKResult] = []
        for seed in seeds:
            self.sync(np.asarray(seed, float))
            r = self.solve(position, rotation, max_iters, pos_tol, rot_tol)
            if r.position_error <= 5 * pos_tol and r.orientation_error <= 5 * rot_tol:
                if all(np.abs(r.q - o.q).max() > 0.05 for o in out):
                    out.append(r)
        out.sort(key=lambda r: float(np.abs(r.q - start).sum()))
        return out

    def forward(self, arm_q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grip-site position and rotation for arm joints ``arm_q`` at the current base pose."""
        self.sync(arm_q)
        T = self.config.get_transform_frame_to_world(self.site, "site")
        return T.translation(), T.rotation().as_matrix()

    def grasp_rotation(self, approach, closing) -> np.ndarray:
        """Rotation of the grip site with its approach (z) along ``approach`` and the fingers
        closing along ``closing`` (made orthogonal to the approach)."""
        a = np.asarray(approach, float)
        a = a / np.linalg.norm(a)
        u = np.asarray(closing, float)
        u = u - a * (u @ a)
        u = u / np.linalg.norm(u)
        w = np.cross(a, u)
        cx, cy = self.closing_axis_site[0], self.closing_axis_site[1]
        e1 = cx * u - cy * w
        e2 = cy * u + cx * w
        return np.column_stack([e1, e2, a])
