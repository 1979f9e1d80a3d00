"""The command line as a whole: what building its parser costs, and the defaults it shows."""

from __future__ import annotations

import json
import subprocess
import sys


def test_building_the_parser_imports_neither_robosuite_nor_torch():
    # every command builds the whole parser first; robosuite's import alone took 3 s of it
    code = ("import json, sys\n"
            "from uamcts.cli import build_parser\n"
            "build_parser()\n"
            "print(json.dumps({m: m in sys.modules for m in ('robosuite', 'torch', 'matplotlib')}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {
        "robosuite": False, "torch": False, "matplotlib": False}


def test_the_tasks_listing_and_a_symbolic_config_do_not_import_robosuite():
    # they need the layouts' names only (uamcts.domain.layout_names), not the layouts
    code = ("import json, sys\n"
            "from uamcts.commands.tasks import rows\n"
            "from uamcts.agent.config import AgentConfig\n"
            "rows('l_shape'); AgentConfig(world='symbolic', layout='island')\n"
            "print(json.dumps('robosuite' in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) is False


def test_the_layout_names_are_the_layouts():
    from uamcts.domain import layout_names
    from uamcts.sim import layouts
    from uamcts.sim.kitchen import KitchenConfig

    assert layout_names.LAYOUT_NAMES == tuple(layouts.LAYOUTS) == layouts.LAYOUT_NAMES
    assert layout_names.DEFAULT_LAYOUT == layouts.DEFAULT_LAYOUT == KitchenConfig().layout


def test_the_agent_defaults_the_parser_shows_are_the_kitchens():
    from uamcts.agent.cli_args import agent_field_defaults
    from uamcts.agent.config import AgentConfig
    from uamcts.sim.kitchen import KitchenConfig

    shown, built = agent_field_defaults(), AgentConfig()
    assert vars(shown) == {k: getattr(built, k) for k in vars(shown)}
    assert (shown.layout, shown.robot) == (KitchenConfig().layout, KitchenConfig().robot)


def test_render_and_plan_show_the_same_layout_and_robot_defaults():
    from uamcts.cli import build_parser

    parser = build_parser()
    render = parser.parse_args(["render", "--out", "x.png"])
    plan = parser.parse_args(["plan", "--task", "T1"])
    assert (render.layout, render.robot) == (plan.layout, plan.robot) == ("galley", "Panda")
