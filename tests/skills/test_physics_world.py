"""PhysicsWorld: the world interface over the physics kitchen, with sub-step observers."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import ACTION_INDEX
from uamcts.domain.world import WorldObserver
from uamcts.skills.physics_world import PhysicsWorld

pytestmark = pytest.mark.slow

NAV = ACTION_INDEX["navigate(sink)"]


class Counter(WorldObserver):
    def __init__(self):
        self.events = []

    def before_primitive(self, world, action):
        self.events.append("before")

    def after_substep(self, world, substep):
        self.events.append(substep)

    def after_primitive(self, world, action, state, outcome):
        self.events.append("after")


@pytest.fixture(scope="module")
def world():
    w = PhysicsWorld()
    yield w
    w.close()


def test_substeps_are_seen_and_change_nothing(world):
    task = get_task("T1")
    world.reset(task, 0)
    plain, plain_out = world.step(NAV)
    counter, frames = Counter(), []
    world.add_observer(counter)
    world.set_frame_callback(lambda w: frames.append(w.kitchen.data.time), every=25)
    try:
        world.reset(task, 0)
        watched, watched_out = world.step(NAV)
    finally:
        world.remove_observer(counter)
        world.set_frame_callback(None)
    # the same physics with and without observers, to the bit
    np.testing.assert_array_equal(plain.facts, watched.facts)
    np.testing.assert_array_equal(plain.features, watched.features)
    assert plain_out == watched_out
    ev = counter.events
    assert ev[0] == "before" and ev[-1] == "after"
    subs = ev[1:-1]
    assert subs and all(isinstance(s, int) for s in subs)
    # one call per physics step; the count restarts with each motion of the primitive
    assert all(b == a + 1 or b == 1 for a, b in zip(subs, subs[1:]))
    assert len(frames) == sum(1 for s in subs if s % 25 == 0) > 0
    assert world.executor.motion.substep_hooks == []  # removed with their observers


def test_step_before_reset_is_refused():
    from uamcts.errors import ConfigError

    with pytest.raises(ConfigError, match="reset"):
        PhysicsWorld().step(NAV)
