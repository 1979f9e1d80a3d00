"""One Kitchen and one Executor per test module: a kitchen build and the IK model cost seconds;
each test starts from its own ``Kitchen.reset(placement, seed)``."""

from __future__ import annotations

import pytest

from uamcts.sim.kitchen import Kitchen, KitchenConfig
from uamcts.skills.executor import Executor


@pytest.fixture(scope="module")
def kitchen():
    return Kitchen(KitchenConfig())


@pytest.fixture(scope="module")
def ex(kitchen):
    return Executor(kitchen)
