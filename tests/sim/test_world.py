"""The world interface: the lifecycle hooks around reset and step, on the symbolic world."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.domain.outcome import Outcome
from uamcts.sim.symbolic_world import SymbolicWorld
from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import ACTION_INDEX
from uamcts.domain.world import FrameRecorder, World, WorldObserver


class Log(WorldObserver):
    def __init__(self):
        self.events = []

    def initialise_episode(self, world, task, seed, state):
        self.events.append(("init", task.id, seed, state.facts.copy()))

    def before_primitive(self, world, action):
        self.events.append(("before", action))

    def after_substep(self, world, substep):
        self.events.append(("substep", substep))

    def after_primitive(self, world, action, state, outcome):
        self.events.append(("after", action, outcome.success))


def test_hooks_run_in_lifecycle_order_and_see_what_the_caller_sees():
    w, log = SymbolicWorld(), Log()
    assert w.add_observer(log) is log and w.observers == (log,)
    s0 = w.reset(get_task("T1"), 3)
    a = ACTION_INDEX["navigate(fridge)"]
    s1, out = w.step(a)
    assert isinstance(out, Outcome)
    kinds = [e[0] for e in log.events]
    assert kinds == ["init", "before", "after"]  # no physics: no sub-steps
    assert log.events[0][1:3] == ("T1", 3)
    np.testing.assert_array_equal(log.events[0][3], s0.facts)
    assert log.events[1] == ("before", a) and log.events[2] == ("after", a, out.success)
    w.remove_observer(log)
    w.step(a)
    assert len(log.events) == 3 and w.observers == ()
    w.remove_observer(log)  # not attached: nothing happens


def test_an_observer_changes_nothing():
    task = get_task("T2")
    plain, watched = SymbolicWorld(), SymbolicWorld()
    watched.add_observer(Log())
    a, b = plain.reset(task, 7), watched.reset(task, 7)
    np.testing.assert_array_equal(a.features, b.features)
    for name in ("navigate(cabinet)", "open(cabinet)", "pickup(mug)"):
        (sa, oa), (sb, ob) = plain.step(ACTION_INDEX[name]), watched.step(ACTION_INDEX[name])
        np.testing.assert_array_equal(sa.facts, sb.facts)
        np.testing.assert_array_equal(sa.features, sb.features)
        assert oa == ob


def test_frames_never_come_from_a_world_without_physics():
    w, frames = SymbolicWorld(), []
    w.set_frame_callback(frames.append, every=1)
    w.reset(get_task("T1"), 0)
    w.step(ACTION_INDEX["navigate(fridge)"])
    assert frames == [] and w.frame() is None and w.kitchen is None
    w.set_frame_callback(None)
    assert w.observers == ()


def test_observers_must_be_observers_and_recorders_need_a_period():
    from uamcts.errors import ConfigError

    with pytest.raises(TypeError, match="WorldObserver"):
        SymbolicWorld().add_observer(lambda *a: None)
    with pytest.raises(ConfigError, match="every must be >= 1"):
        FrameRecorder(print, every=0)


def test_a_world_must_implement_reset_and_step():
    with pytest.raises(TypeError):
        World()  # abstract

    class Relay(World):
        """A world of its own over a symbolic one: the base runs the observers."""

        name = "relay"

        def __init__(self):
            super().__init__()
            self.inner = SymbolicWorld()

        def _reset(self, task, seed):
            return self.inner.reset(task, seed)

        def _step(self, action):
            return self.inner.step(action)

    log = Log()
    with Relay() as w:
        w.add_observer(log)
        assert w.reset(get_task("T1"), 0).facts.any()
        w.step(ACTION_INDEX["navigate(fridge)"])
    assert [e[0] for e in log.events] == ["init", "before", "after"]
