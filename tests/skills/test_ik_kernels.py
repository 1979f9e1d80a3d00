"""ArmIK's own frame-task arithmetic, tasks and QP call give mink's numbers to the bit.

The robot's motions (and with them every recorded physics result) depend on the IK's joint
values; ``uamcts.skills.ik_kernels`` and ArmIK's task classes re-do mink 0.0.5's arithmetic
without its Lie-group objects, and these tests hold them to ``np.array_equal`` against mink's
own classes, ``mink.build_ik`` and ``qpsolvers.solve_problem``.
"""

from __future__ import annotations

import mink
import numpy as np
import pytest
import qpsolvers

from uamcts.domain.tasks import get_task
from uamcts.skills import ik_kernels as K


def _random_pose(rng, angle_scale=1.0, w_negative=False):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(-np.pi, np.pi) * angle_scale
    wxyz = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    if w_negative:
        wxyz = -wxyz
    return mink.SE3(wxyz_xyz=np.concatenate([wxyz, rng.normal(size=3)]))


def _poses(n=200, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        # large turns, small ones, turns below the Taylor thresholds, the quaternion's double cover
        scale = (1.0, 1e-2, 1e-6, 1e-12)[i % 4]
        out.append(_random_pose(rng, scale, w_negative=i % 3 == 0))
    out.append(mink.SE3.identity())
    out.append(mink.SE3(wxyz_xyz=np.array([0.0, 1.0, 0.0, 0.0, 0.1, 0.2, 0.3])))  # half a turn
    return out


def _parts(pose):
    return pose.wxyz_xyz[:4], pose.wxyz_xyz[4:]


def test_the_pose_arithmetic_is_minks_to_the_bit():
    poses = _poses()
    for a, b in zip(poses, poses[1:] + poses[:1]):
        assert np.array_equal(K.se3_log(*_parts(a)), a.log())
        assert np.array_equal(K.se3_jlog(*_parts(a)), a.jlog())
        inv_q, inv_t = K.pose_inverse(*_parts(a))
        assert np.array_equal(np.concatenate([inv_q, inv_t]), a.inverse().wxyz_xyz)
        prod_q, prod_t = K.pose_multiply(*_parts(a), *_parts(b))
        assert np.array_equal(np.concatenate([prod_q, prod_t]), (a @ b).wxyz_xyz)
        # the frame task's error: target minus frame
        err = K.se3_log(*K.pose_multiply(*K.pose_inverse(*_parts(b)), *_parts(a)))
        assert np.array_equal(err, a.minus(b))
        m = a.rotation().as_matrix()
        assert np.array_equal(K.quat_from_matrix(m), mink.SO3.from_matrix(m).wxyz)


def test_a_differing_arithmetic_would_be_seen():
    """The comparisons above are sharp: one rounding's difference in the input is a different
    log (so a kernel that rounded differently from mink would fail them)."""
    a = _poses(4)[0]
    q, t = _parts(a)
    nudged = t.copy()
    nudged[0] = np.nextafter(nudged[0], np.inf)
    assert not np.array_equal(K.se3_log(q, nudged), a.log())


@pytest.fixture(scope="module")
def ik(kitchen):
    from uamcts.skills.ik import ArmIK

    kitchen.reset_task(get_task("T1"), 0)
    return ArmIK(kitchen)


def _mink_tasks(ik):
    """The tasks ArmIK had before its own classes: mink's, with the same costs."""
    task = mink.FrameTask(ik.site, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
    cost = np.full(ik.model.nv, 1e4)
    cost[ik.arm_dof] = 0.0
    return task, mink.DampingTask(ik.model, cost), mink.PostureTask(ik.model, cost=1e-3), \
        [mink.ConfigurationLimit(ik.model)]


def _arm_configurations(ik, kitchen, n, seed=1):
    rng = np.random.default_rng(seed)
    home = np.array(kitchen.robot_spec.home, float)
    return [home + rng.normal(scale=0.3, size=home.shape) for _ in range(n)]


def test_the_tasks_objectives_and_limits_are_minks(ik, kitchen):
    task, damping, posture, limits = _mink_tasks(ik)
    home = np.array(kitchen.robot_spec.home, float)
    pos, rot = ik.forward(home)
    target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot), pos + 0.07)
    ik.task.set_target(target)
    task.set_target(target)
    for q in _arm_configurations(ik, kitchen, 12):
        ik.sync(q)
        posture.set_target(ik.config.q)
        for mine, theirs in ((ik.task, task), (ik.damping, damping), (ik.posture, posture)):
            a, b = mine.compute_qp_objective(ik.config), theirs.compute_qp_objective(ik.config)
            assert np.array_equal(a.H, b.H) and np.array_equal(a.c, b.c), type(theirs).__name__
        assert np.array_equal(ik.task.compute_error(ik.config), task.compute_error(ik.config))
        assert np.array_equal(ik.task.compute_jacobian(ik.config), task.compute_jacobian(ik.config))
        # twice at one configuration (the cache), and the limit's first and later calls
        for _ in range(2):
            a, b = ik.limits[0].compute_qp_inequalities(ik.config, 0.1), limits[0].compute_qp_inequalities(ik.config, 0.1)
            assert np.array_equal(a.G, b.G) and np.array_equal(a.h, b.h)


def _reference_solve(ik, task, damping, posture, limits, position, rotation, max_iters=40,
                     pos_tol=1e-3, rot_tol=1e-2, dt=0.1):
    """ArmIK.solve as it was written on mink's objects, mink.build_ik and qpsolvers."""
    task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rotation), np.asarray(position)))
    posture.set_target(ik.posture.target_q)
    it = 0
    err = task.compute_error(ik.config)
    while it < max_iters and (np.linalg.norm(err[:3]) > pos_tol or np.linalg.norm(err[3:]) > rot_tol):
        problem = mink.build_ik(ik.config, [task, damping, posture], dt, 1e-3, limits)
        dq = qpsolvers.solve_problem(problem, solver="quadprog").x
        ik.config.integrate_inplace(dq / dt, dt)
        err = task.compute_error(ik.config)
        it += 1
    return ik.config.q[ik.arm].copy(), it, float(np.linalg.norm(err[:3]))


def test_a_solve_gives_minks_joint_values_to_the_bit(ik, kitchen):
    reference = _mink_tasks(ik)
    home = np.array(kitchen.robot_spec.home, float)
    pos, rot = ik.forward(home)
    rng = np.random.default_rng(3)
    solved = 0
    for start in _arm_configurations(ik, kitchen, 6, seed=2):
        offset = rng.normal(scale=0.12, size=3)
        turn = mink.SO3.exp(rng.normal(scale=0.4, size=3)).as_matrix()
        target, target_rot = pos + offset, turn @ rot
        for max_iters in (8, 40):  # a path's intermediate solve and a final one
            ik.sync(start)
            mine = ik.solve(target, target_rot, max_iters=max_iters)
            ik.sync(start)
            q, iterations, pos_err = _reference_solve(ik, *reference, target, target_rot, max_iters)
            assert np.array_equal(mine.q, q) and mine.iterations == iterations
            assert mine.position_error == pos_err
            solved += mine.position_error < 1e-3
    assert solved >= 3  # most of these targets are reached: the loop does real work


def test_a_new_target_is_not_answered_with_the_old_targets_error(ik, kitchen):
    home = np.array(kitchen.robot_spec.home, float)
    pos, rot = ik.forward(home)
    ik.sync(home)
    first = ik.task
    first.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot), pos))
    assert np.abs(first.compute_error(ik.config)).max() < 1e-9
    first.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(rot), pos + 0.1))
    assert np.abs(first.compute_error(ik.config)[:3]).max() > 0.05


def test_another_qp_backend_goes_through_minks_own_path(kitchen, monkeypatch):
    """ArmIK(solver=...) other than quadprog builds mink's problem and calls qpsolvers with that
    backend; routed back to quadprog here, it must give the fast path's joint values."""
    from uamcts.skills.ik import ArmIK

    asked = []
    real = qpsolvers.solve_problem

    def solve_problem(problem, solver, **kwargs):
        asked.append(solver)
        return real(problem, solver="quadprog", **kwargs)

    monkeypatch.setattr(qpsolvers, "solve_problem", solve_problem)
    # the kitchen as an episode has it. Never reset, the base stands at the origin and the torso
    # at 0 m (0.2 m after a reset), and there quadprog found no solution to mink's problem for
    # this target: run alone the test failed, after the ``ik`` fixture's reset it passed, so it
    # passed or failed with the order xdist gave the module's tests
    kitchen.reset_task(get_task("T1"), 0)
    other, fast = ArmIK(kitchen, solver="some_backend"), ArmIK(kitchen)
    home = np.array(kitchen.robot_spec.home, float)
    pos, rot = fast.forward(home)
    for ik in (other, fast):
        ik.sync(home)
    a, b = other.solve(pos + np.array([0.06, -0.04, -0.08]), rot), fast.solve(pos + np.array([0.06, -0.04, -0.08]), rot)
    assert asked and set(asked) == {"some_backend"} and len(asked) == a.iterations
    assert np.array_equal(a.q, b.q) and a.iterations == b.iterations > 0


def test_a_quadratic_program_without_solution_raises_ik_infeasible():
    # x <= -1 and x >= 1 (G x <= h): no step satisfies both, as when the arm stands past a limit
    from uamcts.skills.ik import IKInfeasible, _solve_qp

    P, q = np.eye(1), np.zeros(1)
    with pytest.raises(IKInfeasible, match="no solution"):
        _solve_qp(P, q, np.array([[1.0], [-1.0]]), np.array([-1.0, -1.0]))
    assert isinstance(IKInfeasible("x"), mink.MinkError)  # callers catching mink's errors still do
    # a feasible one is solved: min x^2 subject to x >= 1
    assert np.allclose(_solve_qp(P, q, np.array([[-1.0]]), np.array([-1.0])), [1.0])
