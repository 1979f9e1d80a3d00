"""One Kitchen and one Executor per test module: a kitchen build and the IK model cost seconds;
each test starts from its own ``Kitchen.reset(placement, seed)``.

The executor here holds by the weld (``assisted``): these tests check the motions' geometry
against a hold that cannot shift. Friction holds, the default, are checked in
``test_grasp.py`` and ``test_skills_modes.py`` and by the expert episodes of every task."""

from __future__ import annotations

import pytest

from uamcts.sim.kitchen import Kitchen, KitchenConfig
from uamcts.skills.config import GraspMode, SkillConfig
from uamcts.skills.executor import Executor

#: the weld's fixed hold, for the motion tests of this package (see the module docstring)
WELD = SkillConfig(grasp_mode=GraspMode.ASSISTED)


@pytest.fixture(scope="module")
def kitchen():
    return Kitchen(KitchenConfig())


@pytest.fixture(scope="module")
def ex(kitchen):
    return Executor(kitchen, WELD)
