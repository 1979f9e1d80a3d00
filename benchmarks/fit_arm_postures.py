"""Postures for another arm carrying the Panda's hand: IK to the Panda's home and frontal poses.

The skills' clearances, wall margins and hand spans were measured with the Panda. Another arm
carrying the Panda's hand gets the same hand poses at home and at the frontal IK seeds, so the
skills start from the same places: this script solves, for ``ARM``, the IK of the grip site to
the Panda's home pose and to each of its frontal-seed poses (with the torso raised so the
arm's shoulder is as high as the Panda's), from ``--starts`` random starts, and prints the
``RobotSpec`` fields to paste into ``sim/robots.py``. Of the converged solutions, the home is
the one nearest ``--nominal`` (robosuite's own rest posture by default) and each seed the one
nearest the home.

    python benchmarks/fit_arm_postures.py Sawyer
    python benchmarks/fit_arm_postures.py Kinova3 --starts 120
    python benchmarks/fit_arm_postures.py UR5e --elbow-side right --planning-limit 1,-3.14,0

``--elbow-side right`` keeps the solutions whose upper arm stands to the right of
the base's centre line (seen from behind). A UR arm's shoulder offset puts its upper arm 19 cm
to one side at home: on the left (robosuite's own branch) it met the fridge door, which swings
open towards the robot's left, on the way back to the station after opening it.

Station offsets (``RobotSpec.station_offset``) are not fitted here: they were found by running
``benchmarks/expert_sweep.py`` on the arm (docs/skills.md, "Robots").
"""

from __future__ import annotations

import argparse

import mink
import mujoco
import numpy as np
import qpsolvers

import uamcts.sim._robosuite  # noqa: F401  (quiet import first)
from robosuite.models import MujocoWorldBase
from robosuite.models.bases import OmronMobileBase
from robosuite.models.grippers import gripper_factory
from robosuite.models.robots import create_robot

from uamcts.sim.robots import ROBOTS, TORSO_MARGIN, TORSO_TRAVEL

TORSO = "mobilebase0_joint_torso_height"


class _Arm:
    """A robosuite arm with the Panda's hand on the Omron base, at the world origin."""

    def __init__(self, arm: str):
        robot = create_robot(arm, idn=0)
        robot.add_base(OmronMobileBase(idn=0))
        robot.add_gripper(gripper_factory("PandaGripper", idn=0))
        robot.set_base_xpos(np.zeros(3))
        world = MujocoWorldBase()
        world.merge(robot)
        self.nominal = np.asarray(robot.init_qpos, float)
        m = self.model = world.get_model(mode="mujoco")
        joints = [j for j in range(m.njnt) if m.joint(j).name.startswith("robot0_")]
        self.qpos = np.array([m.jnt_qposadr[j] for j in joints])
        self.dof = np.array([m.jnt_dofadr[j] for j in joints])
        self.torso = m.jnt_qposadr[m.joint(TORSO).id]
        self.site = next(m.site(s).name for s in range(m.nsite)
                         if m.site(s).name.startswith("gripper0") and m.site(s).name.endswith("grip_site"))
        lo, hi = m.jnt_range[joints].T.copy()
        continuous = m.jnt_limited[joints] == 0
        lo[continuous], hi[continuous] = -np.pi, np.pi
        self.lo, self.hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
        self.shoulder_joint = joints[1]  # the first pitch joint: where the upper arm turns
        self.joints = joints

    def shoulder_height(self, torso: float) -> float:
        d = mujoco.MjData(self.model)
        d.qpos[self.torso] = torso
        mujoco.mj_kinematics(self.model, d)
        return float(d.xanchor[self.shoulder_joint][2])

    def hand_pose(self, q, torso: float):
        d = mujoco.MjData(self.model)
        d.qpos[self.torso] = torso
        d.qpos[self.qpos] = q
        mujoco.mj_kinematics(self.model, d)
        sid = self.model.site(self.site).id
        return d.site_xpos[sid].copy(), d.site_xmat[sid].reshape(3, 3).copy()

    def solutions(self, pos, R, torso: float, starts: int, rng) -> list[np.ndarray]:
        m = self.model
        config = mink.Configuration(m)
        task = mink.FrameTask(self.site, "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(R), pos))
        cost = np.full(m.nv, 1e4)
        cost[self.dof] = 0.0  # only the arm moves
        tasks, limits = [task, mink.DampingTask(m, cost)], [mink.ConfigurationLimit(m)]
        found: list[np.ndarray] = []
        for i in range(starts):
            q = np.zeros(m.nq)
            q[self.torso] = torso
            q[self.qpos] = self.nominal if i == 0 else rng.uniform(self.lo, self.hi)
            config.update(q)
            for _ in range(150):
                dq = qpsolvers.solve_problem(mink.build_ik(config, tasks, 0.1, 1e-3, limits), solver="quadprog").x
                if dq is None:  # an infeasible QP from this start: give it up
                    break
                config.integrate_inplace(dq / 0.1, 0.1)
                err = task.compute_error(config)
                if np.linalg.norm(err[:3]) < 5e-4 and np.linalg.norm(err[3:]) < 5e-3:
                    break
            if np.linalg.norm(err[:3]) < 2e-3 and np.linalg.norm(err[3:]) < 2e-2:
                q_arm = config.q[self.qpos].copy()
                if all(np.abs(q_arm - o).max() > 0.05 for o in found):
                    found.append(q_arm)
        return found

    def upper_arm_side(self, q, torso: float, elbow_joints) -> float:
        """Sideways position (metres, + left) of the upper arm at ``q``: the mean of the
        collision geoms of the body of the first of ``elbow_joints`` (RobotSpec.elbow_joints),
        the base at the origin facing +x."""
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[self.torso] = torso
        d.qpos[self.qpos] = q
        mujoco.mj_kinematics(m, d)
        body = m.jnt_bodyid[self.joints[elbow_joints[0]]]
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body and (m.geom_contype[g] or m.geom_conaffinity[g])]
        return float(np.mean(d.geom_xpos[geoms, 1]))


def _fmt(q) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in q) + ")"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("arm", help="a robosuite arm class, e.g. Sawyer, Kinova3, IIWA, XArm7")
    ap.add_argument("--starts", type=int, default=80, help="random IK starts per pose (default 80)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--elbow-side", choices=("any", "left", "right"), default="any",
                    help="keep only solutions with the upper arm on this side, seen from behind (default: any)")
    ap.add_argument("--planning-limit", action="append", default=[], metavar="J,LOW,HIGH",
                    help="narrow joint J's range to [LOW, HIGH] radians (RobotSpec.planning_limits); repeatable")
    args = ap.parse_args(argv)
    panda_spec = ROBOTS["Panda"]
    panda, arm = _Arm("Panda"), _Arm(args.arm)
    limits = []  # (joint, low, high): the random starts and the solutions kept stay inside
    for limit in args.planning_limit:
        j, low, high = limit.split(",")
        limits.append((int(j), float(low), float(high)))
        arm.lo[int(j)], arm.hi[int(j)] = float(low), float(high)
    elbow_joints = ROBOTS[args.arm].elbow_joints if args.arm in ROBOTS else (2, 3, 4)
    # the torso (inside its travel) that puts this arm's shoulder at the Panda's shoulder height
    target = panda.shoulder_height(panda_spec.torso_height)
    low, high = TORSO_TRAVEL
    torso = float(np.clip(panda_spec.torso_height + target - arm.shoulder_height(panda_spec.torso_height),
                          low + TORSO_MARGIN, high - TORSO_MARGIN))
    rng = np.random.default_rng(args.seed)
    home = None
    seeds = []
    for i, q_panda in enumerate((panda_spec.home,) + panda_spec.front_seeds):
        pos, R = panda.hand_pose(np.asarray(q_panda, float), panda_spec.torso_height)
        found = [q for q in arm.solutions(pos, R, torso, args.starts, rng)
                 if all(low - 1e-6 <= q[j] <= high + 1e-6 for j, low, high in limits)]
        if args.elbow_side != "any":
            sign = 1.0 if args.elbow_side == "left" else -1.0
            found = [q for q in found if sign * arm.upper_arm_side(q, torso, elbow_joints) > 0.05]
        if not found:
            print(f"# no IK solution for the Panda's {'home' if i == 0 else f'frontal seed {i}'} pose at {pos.round(3)}")
            continue
        ref = arm.nominal if home is None else home
        best = min(found, key=lambda q: float(np.abs(q - ref).sum()))
        if i == 0:
            home = best
        else:
            seeds.append(best)
    print(f'    "{args.arm}": RobotSpec(')
    print(f'        "{args.arm}", "{args.arm}", "PandaGripper",')
    print(f"        home={_fmt(home) if home is not None else None},")
    print(f"        torso_height={torso:.3f},")
    print("        front_seeds=(")
    for q in seeds:
        print(f"            {_fmt(q)},")
    print("        ),")
    print("    ),")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
