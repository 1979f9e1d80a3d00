"""`uamcts expert`: execute the symbolic optimal plan of a task in physics."""

from __future__ import annotations

import argparse
import json

from uamcts.sim.robots import robot_help


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import SEED_HELP, seed_arg, timestep_arg

    parser.add_argument("--task", default="T1", help="task id (default: T1)")
    parser.add_argument("--seed", type=seed_arg(), default=0, help=f"episode seed, {SEED_HELP} (default: 0)")
    parser.add_argument("--layout", default="galley", help="kitchen layout (default: galley)")
    parser.add_argument("--robot", default="Panda", help=robot_help())
    parser.add_argument("--grasp", default="physical", help="grasp mode: physical (default: friction only) "
                        "or assisted (a weld once both finger pads touch: a simulator assist)")
    parser.add_argument("--video", default=None, metavar="FILE.mp4",
                        help="record the episode (missing parent directories are created)")
    parser.add_argument("--camera", default="follow", help="video camera (default: follow)")
    parser.add_argument("--keep-going", action="store_true", help="go on after a failed primitive")
    parser.add_argument("--trace", action="store_true", help="include the per-step trace in the JSON")
    parser.add_argument("--timestep", type=timestep_arg, default=None, metavar="SECONDS",
                        help="physics step, 0.0005-0.01 (default 0.004, the one the skills are "
                             "validated at; a shorter step is slower and closer to continuous "
                             "physics)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_file, output_file
    from uamcts.domain.layout_names import LAYOUT_NAMES
    from uamcts.sim.render import CAMERAS
    from uamcts.sim.robots import note_unvalidated_robot, robot_spec
    from uamcts.domain.tasks import get_task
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
    if args.video is not None:  # before the episode: a bad path must not cost one
        check_output_file(args.video, "--video", suffix=".mp4")

        def callback(kitchen):
            from uamcts.sim.render import KitchenRenderer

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
    if args.video is not None and frames:  # after the result is printed: a failed write does not lose it
        import imageio.v2 as imageio

        with output_file(args.video, "--video") as tmp:
            imageio.mimsave(tmp, frames, fps=20, macro_block_size=1)
    return 0  # a failed episode is a result, not an error (see "success" and "stopped_at")
