"""uamcts.agent: the closed-loop agent of Algorithm 1 and its evaluation (Table I).

Public API::

    from uamcts.agent import Agent, AgentConfig, METHODS
    agent = Agent(AgentConfig(method="full"))
    result = agent.run_episode("T1", seed=0)     # EpisodeResult: success, steps, simulations, ...
"""

from uamcts.agent.config import AGENT_PLANNER_DEFAULTS, METHODS, AgentConfig
from uamcts.agent.episode import FEASIBILITY_KINDS, Agent, EpisodeResult, StepRecord
from uamcts.agent.worlds import WORLDS, make_world

__all__ = ["AGENT_PLANNER_DEFAULTS", "Agent", "AgentConfig", "EpisodeResult", "FEASIBILITY_KINDS",
           "METHODS", "StepRecord", "WORLDS", "make_world"]
