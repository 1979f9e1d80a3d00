"""KitchenEnv: the gymnasium API contract, seeding, observation and info keys."""

from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from uamcts.errors import ConfigError
from uamcts.skills.env import KitchenEnv
from uamcts.domain.outcome import Outcome
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS, NUM_FACTS

RESET_INFO = {"state", "initial", "progress", "success"}
STEP_INFO = {"outcome", "state", "success", "progress", "violation", "action", "predicted_facts"}


@pytest.fixture(scope="module")
def env():
    e = KitchenEnv("T1")
    yield e
    e.close()


def _precondition_action(env) -> int:
    """An action whose precondition fails in the current state (instant: nothing moves)."""
    from uamcts.domain.rules import precondition_failure

    facts = env.state.facts
    return next(a.index for a in ACTIONS if precondition_failure(facts, a) and a.verb.value == "put")


def test_spaces(env):
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == NUM_ACTIONS
    assert set(env.observation_space.spaces) == {"facts", "features"}
    assert env.observation_space["facts"].n == NUM_FACTS
    assert env.observation_space["features"].shape == (NUM_FEATURES,)


def test_reset_obs_and_info(env):
    obs, info = env.reset(seed=0)
    assert set(obs) == {"facts", "features"}
    assert obs["facts"].dtype == np.int8 and obs["facts"].shape == (NUM_FACTS,)
    assert obs["features"].dtype == np.float32 and obs["features"].shape == (NUM_FEATURES,)
    assert set(np.unique(obs["facts"])) <= {0, 1}
    assert obs in env.observation_space
    assert RESET_INFO <= set(info)
    assert isinstance(info["state"], State) and not info["success"]
    assert 0.0 <= float(info["progress"]) <= 1.0
    np.testing.assert_array_equal(obs["facts"], info["state"].facts.astype(np.int8))


def test_reset_seed_is_deterministic(env):
    o1, i1 = env.reset(seed=5)
    o2, i2 = env.reset(seed=5)
    np.testing.assert_array_equal(o1["facts"], o2["facts"])
    np.testing.assert_allclose(o1["features"], o2["features"], atol=1e-6)
    o3, _ = env.reset(seed=6)
    assert not np.allclose(o1["features"], o3["features"])  # another seed, other initial conditions
    # and across environments
    other = KitchenEnv("T1")
    o4, _ = other.reset(seed=5)
    other.close()
    np.testing.assert_array_equal(o1["facts"], o4["facts"])
    np.testing.assert_allclose(o1["features"], o4["features"], atol=1e-6)


def test_step_obs_reward_and_info(env):
    env.reset(seed=0)
    a = _precondition_action(env)
    obs, reward, terminated, truncated, info = env.step(a)
    assert obs in env.observation_space
    assert reward == 0.0 and terminated is False and truncated is False
    assert STEP_INFO <= set(info)
    assert isinstance(info["outcome"], Outcome) and not info["outcome"].success
    assert info["violation"] == "precondition" and info["action"] == ACTIONS[a].name
    assert info["predicted_facts"].shape == (NUM_FACTS,)
    # a numpy integer is accepted as well
    env.step(np.int64(a))


def test_truncates_at_max_steps():
    e = KitchenEnv("T1", max_steps=2)
    e.reset(seed=0)
    a = _precondition_action(e)
    assert e.step(a)[3] is False
    assert e.step(a)[3] is True
    e.close()


def test_task_option_and_errors(env):
    _, info = env.reset(seed=0, options={"task": "T3"})
    assert env.task.id == "T3"
    env.reset(seed=0, options={"task": "T1"})
    with pytest.raises(ConfigError):
        KitchenEnv("T1", max_steps=0)
    fresh = KitchenEnv("T1")
    with pytest.raises(ConfigError, match="reset"):
        fresh.step(0)
    fresh.close()
    with pytest.raises(ConfigError, match=f"0..{NUM_ACTIONS - 1}"):
        env.step(NUM_ACTIONS)


def test_action_text():
    assert KitchenEnv.action_text(ACTIONS[0].index) == ACTIONS[0].text


def test_gymnasium_check_env():
    """gymnasium's checker passes on the bare environment (step-info determinism included:
    ``Outcome`` equality ignores its wall time)."""
    e = KitchenEnv("T1")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the unbounded Box features
            check_env(e, skip_render_check=True)
    finally:
        e.close()


def test_outcome_equality_ignores_wall_time():
    a = Outcome(True, None, "", 10, 1.0)
    b = dataclasses.replace(a, wall_time_s=2.0)
    assert a == b  # wall time is a measurement, not part of the outcome
