"""Agents shared by the agent tests (loading the world model and the scorer and prior backends is
the expensive part, so each configuration is built once per test process)."""

from __future__ import annotations

import pytest

from agent_helpers import FULL, WM
from uamcts.agent import Agent


@pytest.fixture(scope="session")
def full_agent():
    agent = Agent(FULL)
    yield agent
    agent.close()


@pytest.fixture(scope="session")
def wm_agent():
    agent = Agent(WM)
    yield agent
    agent.close()
