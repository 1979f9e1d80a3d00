"""`uamcts render`: the initial scene of a task, rendered headless to a PNG."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # the agent's defaults, which are the kitchen's (tests/test_cli.py): the layouts' module
    # would import robosuite to build the parser of every command
    from uamcts.agent.cli_args import CAPS, SEED_HELP, agent_field_defaults, int_arg, seed_arg
    from uamcts.sim.render import DEFAULT_CAMERA

    defaults = agent_field_defaults()
    DEFAULT_LAYOUT, DEFAULT_ROBOT = defaults.layout, defaults.robot

    parser.add_argument("--task", default="T1", help="task id (default: T1)")
    parser.add_argument("--seed", type=seed_arg(), default=0, help=f"episode seed, {SEED_HELP} (default: 0)")
    parser.add_argument("--layout", default=DEFAULT_LAYOUT, help=f"kitchen layout (default: {DEFAULT_LAYOUT})")
    parser.add_argument("--robot", default=DEFAULT_ROBOT, help=f"robot arm (default: {DEFAULT_ROBOT})")
    parser.add_argument("--camera", default=DEFAULT_CAMERA, help=f"camera (default: {DEFAULT_CAMERA})")
    parser.add_argument("--size", type=int_arg("--size", 8, CAPS["size"]), default=512, metavar="PIXELS",
                        help=f"image width in pixels, 8-{CAPS['size']} (default: 512)")
    parser.add_argument("--out", required=True, metavar="FILE.png",
                        help="output PNG file (missing parent directories are created)")
    parser.add_argument("--json", action="store_true", help="print what was rendered as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_file, output_file
    from uamcts.errors import UnknownNameError
    from uamcts.domain.initial import check_layout
    from uamcts.sim.render import CAMERAS
    from uamcts.sim.robots import robot_spec
    from uamcts.domain.tasks import get_task

    # every argument before the kitchen is built
    out = check_output_file(args.out, "--out", suffix=".png")
    if args.camera not in CAMERAS:
        raise UnknownNameError("camera", args.camera, CAMERAS)
    task = get_task(args.task)
    check_layout(args.layout)
    robot_spec(args.robot)

    from uamcts.sim.kitchen import Kitchen, KitchenConfig
    from uamcts.sim.predicates import read_state
    from uamcts.sim.render import KitchenRenderer, save_png

    kitchen = Kitchen(KitchenConfig(layout=args.layout, robot=args.robot))
    initial = kitchen.reset_task(task, args.seed)
    height = max(8, int(args.size * 0.625)) if args.camera in ("overview", "topdown") else args.size
    with KitchenRenderer(kitchen, args.size, height, shadows=True) as renderer:
        image = renderer.render(args.camera)
    with output_file(out, "--out") as tmp:
        save_png(image, tmp)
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
