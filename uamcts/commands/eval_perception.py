"""`uamcts eval-perception`: how well the agent's belief from its cameras tracks the simulator.

The expert's plans for T1-T5 are executed in physics while the state estimator follows on the
head and wrist cameras; after every step its belief is compared with the facts read from physics.
See docs/perception.md for the definitions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import robot_help

    parser.add_argument("--checkpoint", default=None, metavar="PATH",
                        help="perception checkpoint directory or file (default: the shipped one)")
    parser.add_argument("--seeds", default="0-3", help="episode seeds, e.g. 0-3 or 0,5,9 (default 0-3)")
    parser.add_argument("--layout", default="galley,island",
                        help="layouts, comma-separated (default galley,island: island was never "
                             "trained on)")
    parser.add_argument("--robot", default="Panda", help=robot_help())
    parser.add_argument("--tasks", default="T1,T2,T3,T4,T5", help="task ids (default T1-T5)")
    parser.add_argument("--frames-checkpoint", default=None, metavar="PATH",
                        help="the frames scorer whose VOC is measured on the same frames "
                             "(default: the shipped one)")
    parser.add_argument("--no-voc", action="store_true", help="skip the frames scorer's VOC")
    parser.add_argument("--workers", type=int, default=1, choices=range(1, 9), metavar="N",
                        help="episodes in parallel, 1-8 (default 1)")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="also write the figures to FILE (.json)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")


def _lines(name: str, s: dict) -> list[str]:
    k = s["fact_accuracy_by_kind"]
    lat = s["latency_ms"]
    return [f"{name}: {s['episodes']} episodes, {s['steps']} steps",
            f"  fact accuracy {s['fact_accuracy']:.4f} (shown by cameras {k.get('visual', 0):.4f}, "
            f"odometry {k.get('proprio', 0):.4f}, memory {k.get('memory', 0):.4f})",
            f"  whole-state exact match {s['exact_match']:.3f}; the task's facts {s['task_facts_exact_match']:.3f}",
            f"  object position error {s['position_error_m']:.3f} m (median); joints {s['joint_error']:.3f}",
            f"  capture + network {lat['perceive_median']:.0f} ms median, {lat['perceive_p90']:.0f} ms p90"] + (
                [f"  VOC: frames scorer {s['voc']['frames_scorer']:.3f}, learned scorer on the true "
                 f"facts {s['voc']['learned_scorer_on_true_facts']:.3f}"] if s.get("voc") else [])


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_file, parse_seeds, write_output_text
    from uamcts.errors import ConfigError, UnknownNameError
    from uamcts.models.perception.evaluation import evaluate_perception
    from uamcts.models.perception.model import PerceptionModel
    from uamcts.domain.layout_names import LAYOUT_NAMES
    from uamcts.sim.robots import robot_spec
    from uamcts.domain.tasks import TASK_IDS

    seeds = parse_seeds(args.seeds, "--seeds", max_count=1000)
    layouts = [s for s in args.layout.split(",") if s]
    for lay in layouts:
        if lay not in LAYOUT_NAMES:
            raise UnknownNameError("layout", lay, LAYOUT_NAMES)
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        if t not in TASK_IDS:
            raise UnknownNameError("task", t, TASK_IDS)
    if not layouts or not tasks:
        raise ConfigError("--layout and --tasks must name at least one each")
    robot_spec(args.robot)
    if args.out is not None:
        check_output_file(args.out, "--out", suffix=".json")
    model = PerceptionModel.load(args.checkpoint)  # a missing or damaged checkpoint: exit 2 now
    frames = None
    if not args.no_voc:
        from uamcts.models.scorers.frames import load_frames_checkpoint

        frames = str(load_frames_checkpoint(args.frames_checkpoint)[2].parent)
    result = evaluate_perception(seeds, layouts, args.robot, tasks,
                                 checkpoint=str(model.path.parent), workers=args.workers,
                                 progress=not args.json, frames_checkpoint=frames)
    result = {"checkpoint": str(model.path), "robot": args.robot, "seeds": seeds, **result}
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for name in ["all"] + layouts:
            print("\n".join(_lines(name, result[name])))
    if args.out is not None:
        write_output_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    return 0
