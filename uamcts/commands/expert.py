"""`uamcts expert`: execute the symbolic optimal plan of a task in physics."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from uamcts.errors import ConfigError
from uamcts.scenes.robots import robot_help


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", default="T1", help="task id (default: T1)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument("--layout", default="galley", help="kitchen layout (default: galley)")
    parser.add_argument("--robot", default="Panda", help=robot_help())
    parser.add_argument("--grasp", default="assisted", help="grasp mode: assisted (default) or physical")
    parser.add_argument("--video", default=None, metavar="FILE.mp4", help="record the episode")
    parser.add_argument("--camera", default="follow", help="video camera (default: follow)")
    parser.add_argument("--keep-going", action="store_true", help="go on after a failed primitive")
    parser.add_argument("--trace", action="store_true", help="include the per-step trace in the JSON")
    parser.add_argument("--timestep", type=float, default=None, metavar="SECONDS",
                        help="physics step (default 0.004, the one the skills are validated at; "
                             "0.0005-0.01; 0.002 gives the earlier sessions' physics)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.scenes.layout_names import LAYOUT_NAMES
    from uamcts.scenes.render import CAMERAS
    from uamcts.scenes.robots import note_unvalidated_robot, robot_spec
    from uamcts.scenes.tasks import get_task
    from uamcts.errors import UnknownNameError
    from uamcts.skills.config import SkillConfig
    from uamcts.skills.expert import run_expert

    get_task(args.task)
    robot_spec(args.robot)
    note_unvalidated_robot(args.robot)
    if args.layout not in LAYOUT_NAMES:
        raise UnknownNameError("layout", args.layout, LAYOUT_NAMES)
    if args.camera not in CAMERAS:
        raise UnknownNameError("camera", args.camera, CAMERAS)
    config = SkillConfig(grasp_mode=args.grasp)
    frames = []
    callback = None
    renderer = {}
    if args.video:
        if Path(args.video).suffix.lower() != ".mp4":
            raise ConfigError(f"--video must name an .mp4 file, got {args.video!r}")

        def callback(kitchen):
            from uamcts.scenes.render import KitchenRenderer

            if "r" not in renderer:
                renderer["r"] = KitchenRenderer(kitchen, 480, 320)
            frames.append(renderer["r"].render(args.camera))

    try:
        result = run_expert(args.task, args.seed, args.layout, args.robot, config,
                            stop_on_failure=not args.keep_going, frame_callback=callback,
                            timestep=args.timestep)
    finally:
        if "r" in renderer:  # free the GL context before the interpreter tears EGL down
            renderer["r"].close()
    if args.video and frames:
        import imageio.v2 as imageio

        Path(args.video).parent.mkdir(parents=True, exist_ok=True)
        imageio.mimsave(args.video, frames, fps=20, macro_block_size=1)
    out = result.to_dict()
    if not args.trace:
        out.pop("trace")
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{result.task} seed {result.seed} ({result.layout}, {result.robot}): "
              f"{'success' if result.success else 'FAILED at ' + str(result.stopped_at)}; "
              f"{result.steps}/{result.plan_length} steps, {result.violations} violations "
              f"{result.violation_kinds or ''}, {result.sim_time_s:.1f} s simulated in {result.wall_time_s:.1f} s")
    return 0  # a failed episode is a result, not an error (see "success" and "stopped_at")
