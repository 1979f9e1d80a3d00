"""An imagined State rendered in a scratch kitchen: what it writes, and what it leaves alone."""

import numpy as np
import pytest

from uamcts.skills.env import KitchenEnv
from uamcts.sim.imagine import ImaginedRenderer
from uamcts.domain.state import FEATURE_INDEX, State
from uamcts.domain.vocabulary import FACT_INDEX


@pytest.fixture(scope="module")
def live():
    env = KitchenEnv("T1")
    _, info = env.reset(seed=0)
    yield env, info["state"]
    env.close()


def test_the_observed_state_renders_like_the_live_kitchen(live):
    from uamcts.sim.render import KitchenRenderer

    env, state = live
    lr = KitchenRenderer(env.kitchen, 96)
    r = ImaginedRenderer(like=env.kitchen, width=96)
    try:
        assert np.abs(lr.render("overview").astype(int) - r.render(state).astype(int)).mean() < 0.5
    finally:
        r.close()
        lr.close()


def test_imagined_doors_water_and_poses_are_written_and_the_live_kitchen_is_untouched(live):
    env, state = live
    rgba_before = env.kitchen.model.geom_rgba.copy()
    qpos_before = env.kitchen.data.qpos.copy()
    r = ImaginedRenderer(like=env.kitchen, width=96)
    try:
        f = state.features.copy()
        f[FEATURE_INDEX["microwave.joint"]] = 1.0
        facts = state.facts.copy()
        facts[FACT_INDEX["is_on(faucet)"]] = True
        r.write(State(facts, f))
        k = r.kitchen
        j = k.km.joints["microwave.joint"]
        assert k.data.qpos[j.qpos] == pytest.approx(j.open_value)
        assert k.model.geom_rgba[k.km.indicators["faucet"], 3] > 0  # running water shown
        assert k.model.geom_rgba[k.km.indicators["mug_dirt"], 3] == 1.0  # the mug is dirty
        np.testing.assert_array_equal(env.kitchen.model.geom_rgba, rgba_before)
        np.testing.assert_array_equal(env.kitchen.data.qpos, qpos_before)
        before = r.render(state)
        after = r.render(State(facts, f))
        assert np.abs(before.astype(int) - after.astype(int)).mean() > 0.1
    finally:
        r.close()
