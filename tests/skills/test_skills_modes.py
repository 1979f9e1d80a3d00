"""Grasp modes, determinism, every action on a fresh task episode (never an exception), and the
scripted expert."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.sim import predicates
from uamcts.sim.kitchen import Kitchen, KitchenConfig, Placement
from uamcts.domain.outcome import Outcome, Violation
from uamcts.sim.predicates import held_object, read_state
from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS
from uamcts.skills.config import GraspMode, SkillConfig
from uamcts.skills.executor import Executor

TABLE = Placement("dining_table", {"apple": "dining_table", "knife": "dining_table", "bread": "dining_table"})


def _welds_active(kitchen) -> bool:
    return bool(kitchen.data.eq_active[list(kitchen.km.grasp_welds.values())].any())


def test_default_grasp_mode_is_friction_only():
    assert SkillConfig().grasp_mode is GraspMode.PHYSICAL
    assert SkillConfig(grasp_mode="assisted").grasp_mode is GraspMode.ASSISTED
    assert SkillConfig(grasp_mode="physical").grasp_mode is GraspMode.PHYSICAL


def test_assisted_pickup_welds_after_contact(kitchen):
    kitchen.reset(TABLE, seed=0)
    kitchen.servo.gripper_closed = False
    o = Executor(kitchen, SkillConfig(grasp_mode="assisted")).execute("pickup(apple)")
    assert o.success, o.detail
    assert kitchen.grasped == "apple" and _welds_active(kitchen)
    assert read_state(kitchen).holds("holding", "apple")


@pytest.mark.parametrize("obj", ["apple", "knife"])
def test_physical_pickup_never_raises_and_holds_by_friction(kitchen, obj):
    kitchen.reset(TABLE, seed=0)
    kitchen.servo.gripper_closed = False
    ex = Executor(kitchen, SkillConfig(grasp_mode="physical"))
    o = ex.execute(f"pickup({obj})")
    assert isinstance(o, Outcome)
    assert o.success or isinstance(o.violation, Violation)
    # physical: no weld, ever; the hand knows what it closed on and squeezes it
    assert not _welds_active(kitchen)
    held = held_object(kitchen)
    assert read_state(kitchen).holds("holding", obj) == (held == obj)
    if o.success:
        assert held == obj and kitchen.grasped == obj
        assert kitchen.servo.squeeze is not None and kitchen.servo.squeeze >= 20.0
        left, right = predicates._finger_contacts(kitchen)
        assert obj in left or obj in right
        assert predicates.finger_aperture(kitchen) > predicates.HELD_APERTURE
        # let go: with no weld, holding() follows the fingers at once
        kitchen.servo.gripper_closed = False
        kitchen.step(300)
        assert held_object(kitchen) is None
        assert not read_state(kitchen).holds("holding", obj)


def _run(placement, seed, actions):
    k = Kitchen(KitchenConfig())
    k.reset(placement, seed=seed)
    ex = Executor(k)
    outcomes = [ex.execute(a) for a in actions]
    return read_state(k), outcomes


def test_same_seed_and_actions_give_the_same_state():
    actions = ["pickup(apple)", "navigate(sink)"]
    s1, o1 = _run(TABLE, 3, actions)
    s2, o2 = _run(TABLE, 3, actions)
    assert [(o.success, o.violation, o.physics_steps) for o in o1] == [(o.success, o.violation, o.physics_steps) for o in o2]
    assert np.array_equal(s1.facts, s2.facts)
    np.testing.assert_allclose(s1.features, s2.features, atol=1e-6)
    assert s1.holds("holding", "apple") and s1.holds("at", "sink")


def _restore(kitchen, snap, eq_active):
    kitchen.restore(snap)
    # KitchenSnapshot does not carry data.eq_active (reported bug): without this, an object picked
    # up after the snapshot stays welded to the hand
    kitchen.data.eq_active[:] = eq_active


@pytest.mark.slow
def test_every_action_on_a_fresh_t1_episode_gives_an_outcome(kitchen):
    # seed 1: the robot starts at the drawer, so a pickup and an open are feasible as well as
    # the navigations
    kitchen.reset_task(get_task("T1"), 1)
    ex = Executor(kitchen)
    snap, eq = kitchen.snapshot(), kitchen.data.eq_active.copy()
    start = read_state(kitchen)
    seen: dict[str, int] = {}
    for i in range(NUM_ACTIONS):
        _restore(kitchen, snap, eq)
        assert np.array_equal(read_state(kitchen).facts, start.facts)
        o = ex.execute(i)
        assert isinstance(o, Outcome), ACTIONS[i].name
        assert o.success == (o.violation is None)
        if o.violation is Violation.PRECONDITION:
            assert o.physics_steps == 0 and o.detail
        kind = "success" if o.success else o.violation.value
        seen[kind] = seen.get(kind, 0) + 1
    assert seen.get("success", 0) >= 8  # the navigations to the other stations, and more
    assert seen.get("precondition", 0) >= NUM_ACTIONS // 2


@pytest.mark.slow
@pytest.mark.parametrize("task,robot", [("T1", "Panda"), ("T2", "Panda"), ("T3", "Panda"), ("T4", "Panda"),
                                        ("T5", "Panda"), ("T2", "Sawyer")])
def test_expert_seed0_galley_succeeds(task, robot):
    """The symbolic optimal plan succeeds in physics with no violation; the Sawyer works from
    its own station offset (T2 reaches into the fridge past its open door)."""
    from uamcts.skills.expert import run_expert

    r = run_expert(task, 0, "galley", robot)
    assert r.success, (r.stopped_at, r.trace[-1] if r.trace else None)
    assert r.violations == 0 and r.steps == r.plan_length
    assert r.facts_match_steps == r.steps


def test_the_physics_step_is_a_kitchen_setting_the_motions_count_with():
    """KitchenConfig.timestep sets the model's step; the motions turn durations into steps with
    it (a second's wait is 500 steps at 2 ms, 250 at the default 4 ms)."""
    from uamcts.errors import SceneError
    from uamcts.skills.executor import Executor

    for dt, steps in ((0.002, 500), (0.004, 250)):
        k = Kitchen(KitchenConfig(timestep=dt))
        k.reset_task(get_task("T1"), seed=0)
        assert k.model.opt.timestep == dt
        motion = Executor(k).motion
        assert motion.dt == dt
        # the monitors every 8 ms and the object-state rules every 20 ms, at either step
        assert (motion.monitor_every, motion.state_update_every) == {0.002: (4, 10), 0.004: (2, 5)}[dt]
        motion.steps = 0
        t0 = k.data.time
        assert motion.wait(1.0) is None
        assert motion.steps == steps and k.data.time - t0 == pytest.approx(1.0)
    with pytest.raises(SceneError, match=r"timestep must be between 0.0005 and 0.01 s"):
        Kitchen(KitchenConfig(timestep=0.05))


def test_expert_with_a_bad_timestep_is_one_line_and_exit_2(capsys):
    from uamcts.cli import main

    with pytest.raises(SystemExit) as e:  # refused by the argument's type, before any work
        main(["expert", "--task", "T1", "--timestep", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--timestep" in err[-1] and "'0'" in err[-1] and "Traceback" not in "".join(err), err


@pytest.mark.slow
def test_expert_at_the_earlier_2ms_step_succeeds():
    """The step the sweeps kept before commit ee7c9c0 ran at (docs/skills.md): the same plan
    still succeeds there, with the episode's simulated time made of 2 ms steps."""
    from uamcts.skills.expert import run_expert

    r = run_expert("T2", 0, "galley", "Panda", timestep=0.002)
    assert r.success and r.violations == 0 and r.facts_match_steps == r.steps
    assert r.sim_time_s / r.physics_steps == pytest.approx(0.002, rel=0.02)
