"""The agent's perception setting: validated, hash-neutral at privileged, labelled in every row,
and the referee judging on the simulator's facts whatever the agent believes."""

from __future__ import annotations

import pytest

from uamcts.agent.config import AgentConfig
from uamcts.agent.perception import (PrivilegedPerception, belief_diff, belief_errors,
                                     make_perception)
from uamcts.errors import ConfigError, UnknownNameError
from uamcts.domain.state import State


def test_perception_is_checked_and_needs_physics_to_be_learned():
    with pytest.raises(UnknownNameError, match="sonar"):
        AgentConfig(perception="sonar")
    with pytest.raises(ConfigError, match="cameras"):
        AgentConfig(world="symbolic", perception="learned")
    with pytest.raises(ConfigError, match="cameras"):
        make_perception("learned", "symbolic")


def test_privileged_perception_keeps_every_configuration_hash():
    a, b = AgentConfig(), AgentConfig(perception="privileged")
    assert a.config_hash() == b.config_hash()
    assert "perception" not in a.to_dict()
    assert AgentConfig(perception="learned").config_hash() != a.config_hash()
    assert AgentConfig(perception="learned").to_dict()["perception"] == "learned"


def test_privileged_perception_is_the_world_state_and_says_so():
    p = PrivilegedPerception("physics")
    s = State.from_facts(["at(sink)"])
    assert p.reset(None, s) is s and p.update(None, 0, None, s) is s
    assert p.label.startswith("privileged") and p.uncertainty([0]) is None


def test_belief_errors_name_what_was_believed_wrongly():
    truth = State.from_facts(["at(sink)", "in(mug,cabinet)"])
    belief = State.from_facts(["at(sink)", "in(mug,fridge)"])
    assert belief_errors(belief, truth) == 2
    assert sorted(belief_diff(belief, truth)) == ["+in(mug,fridge)", "-in(mug,cabinet)"]


def test_a_symbolic_episode_records_no_belief(tmp_path):
    from uamcts.agent import Agent

    agent = Agent(AgentConfig(world="symbolic", method="wm+llm", num_simulations=8, max_steps=3))
    r = agent.run_episode("T3", 0)
    assert r.backends["perception"].startswith("privileged")
    assert all(s.belief_errors is None and s.u_state is None for s in r.trace)


@pytest.mark.slow
def test_a_physics_episode_on_learned_perception_and_the_frames_scorer():
    """The shipped perception and frame-scorer checkpoints, end to end in the physics kitchen:
    the agent plans from its belief, the referee judges the simulator's facts."""
    from uamcts.agent import Agent

    agent = Agent(AgentConfig(method="full", perception="learned", scorer="frames",
                              num_simulations=16, max_steps=3))
    try:
        r = agent.run_episode("T3", 0)
    finally:
        agent.close()
    assert r.backends["perception"].startswith("learned")
    assert r.backends["scorer"] == "frames"
    assert r.steps == 3
    for s in r.trace:
        assert isinstance(s.belief_errors, int) and s.belief_errors == len(s.belief_diff)
        assert 0.0 <= s.u_state <= 1.0
        assert 0.0 <= s.phi <= 1.0 and s.u_vlm is not None
    assert r.backend_usage["scorer"]["fallbacks"] == 0
