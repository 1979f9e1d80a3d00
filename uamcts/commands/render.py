"""`uamcts render`: the initial scene of a task, rendered headless to a PNG."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uamcts.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # the agent's defaults, which are the kitchen's (tests/test_cli.py): the layouts' module
    # would import robosuite to build the parser of every command
    from uamcts.agent.cli_args import agent_field_defaults
    from uamcts.scenes.render import DEFAULT_CAMERA

    defaults = agent_field_defaults()
    DEFAULT_LAYOUT, DEFAULT_ROBOT = defaults.layout, defaults.robot

    parser.add_argument("--task", default="T1", help="task id (default: T1)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument("--layout", default=DEFAULT_LAYOUT, help=f"kitchen layout (default: {DEFAULT_LAYOUT})")
    parser.add_argument("--robot", default=DEFAULT_ROBOT, help=f"robot arm (default: {DEFAULT_ROBOT})")
    parser.add_argument("--camera", default=DEFAULT_CAMERA, help=f"camera (default: {DEFAULT_CAMERA})")
    parser.add_argument("--size", type=int, default=512, help="image width in pixels (default: 512)")
    parser.add_argument("--out", required=True, help="output PNG file")
    parser.add_argument("--json", action="store_true", help="print what was rendered as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.scenes.kitchen import Kitchen, KitchenConfig
    from uamcts.scenes.predicates import read_state
    from uamcts.scenes.render import CAMERAS, KitchenRenderer, save_png
    from uamcts.scenes.tasks import get_task
    from uamcts.errors import UnknownNameError

    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out must name a .png file, got {args.out!r}")
    if args.camera not in CAMERAS:
        raise UnknownNameError("camera", args.camera, CAMERAS)
    task = get_task(args.task)
    kitchen = Kitchen(KitchenConfig(layout=args.layout, robot=args.robot))
    initial = kitchen.reset_task(task, args.seed)
    height = max(8, int(args.size * 0.625)) if args.camera in ("overview", "topdown") else args.size
    with KitchenRenderer(kitchen, args.size, height, shadows=True) as renderer:
        image = renderer.render(args.camera)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_png(image, out)
    facts = read_state(kitchen).true_facts()
    if args.json:
        print(json.dumps({"out": str(out), "task": task.id, "seed": args.seed, "layout": args.layout,
                          "robot": args.robot, "camera": args.camera,
                          "width": image.shape[1], "height": image.shape[0],
                          "initial": initial.to_dict(), "facts": facts}, indent=2))
    else:
        print(f"wrote {out} ({image.shape[1]}x{image.shape[0]}, {args.camera}): {task.id} seed {args.seed} "
              f"on {args.layout}; {len(facts)} facts true")
    return 0
