"""`uamcts demo`: T1 with the full method in the default kitchen, headless; writes runs/demo/."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import CAPS, SEED_HELP, add_agent_arguments, int_arg, seed_arg

    parser.add_argument("--task", default="T1", help="task id: T1-T5 or <suite>/<id> (default: T1)")
    parser.add_argument("--instruction", default=None, metavar="TEXT",
                        help="what the agent is told (default: the task's text); the task's goal "
                             "judges success")
    parser.add_argument("--seed", type=seed_arg(), default=0,
                        help=f"episode seed, {SEED_HELP} (default: 0)")
    parser.add_argument("--out", default="runs/demo", metavar="DIR",
                        help="output directory: new, empty, or an earlier demo's (default: runs/demo)")
    parser.add_argument("--no-video", action="store_true", help="skip episode.mp4 (faster)")
    parser.add_argument("--video-every", type=int_arg("--video-every", 1, CAPS["video_every"]),
                        default=60, metavar="STEPS",
                        help=f"physics steps between video frames, 1-{CAPS['video_every']} "
                             "(default: 60, 0.24 s at the default 4 ms step)")
    parser.add_argument("--camera", default="follow", help="video camera (default: follow)")
    add_agent_arguments(parser)
    from uamcts.agent.instructions import add_language_arguments

    add_language_arguments(parser, goal=False)
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent import Agent
    from uamcts.agent.cli_args import (agent_config, check_output_dir, check_world_model,
                                       output_error)
    from uamcts.errors import ConfigError, UnknownNameError
    from uamcts.sim.render import CAMERAS
    from uamcts.domain.tasks import get_task

    task = get_task(args.task)
    if args.camera not in CAMERAS:
        raise UnknownNameError("camera", args.camera, CAMERAS)
    if args.video_every < 1:
        raise ConfigError(f"--video-every must be >= 1, got {args.video_every}")
    from uamcts.agent.instructions import check_understood, initial_observation, with_grounder
    from uamcts.models.grounders import make_grounder

    config = with_grounder(agent_config(args), args)
    check_world_model(config.world_model)
    if args.instruction is not None and not args.instruction.strip():
        raise ConfigError(f"--instruction must not be empty, got {args.instruction!r}")
    # before the episode: a directory that is new, empty or an earlier demo's
    out = check_output_dir(args.out, "--out",
                           must_be_empty_or_resumable=("summary.json", "episode.jsonl"))
    with make_grounder(config.grounder, **config.grounder_options) as grounder:
        check_understood(grounder, args.instruction or task.instruction,
                         initial_observation(task, config.layout, args.seed), force=args.force)
    t0 = time.perf_counter()
    agent = Agent(config)
    frames: list = []
    video = not args.no_video and config.world == "physics"
    try:
        if video:
            _record(agent, frames, args.camera, args.video_every)

        def show(rec, _world) -> None:
            if not args.json:
                mark = "ok" if rec.success else f"FAILED ({rec.violation})"
                print(f"  {rec.step + 1:2d}. {rec.action_name:26s} {mark:22s} {rec.simulations:3d} "
                      f"sims  Phi {_f(rec.phi)}  progress {rec.progress:.2f}", flush=True)

        result = agent.run_episode(task, args.seed, instruction=args.instruction, on_step=show)
        first = agent.first_search
        # the same first decision searched without priors and shaping ("wm"): the paper's
        # "search tree with and without priors"
        baseline = _first_decision(agent, result, args.seed, "wm")
    finally:
        agent.close()
    try:
        out.mkdir(parents=True, exist_ok=True)
        files, summary = _write(out, task, args, result, first, baseline, frames, video, t0)
    except (OSError, ConfigError) as err:  # the episode is not lost: its result is printed
        print(json.dumps(result.to_dict(trace=False), indent=2) if args.json else
              f"{task.id}: {'SUCCESS' if result.success else 'FAILED (' + result.end_reason + ')'}: "
              f"{result.steps} primitives, {result.simulations} simulations")
        raise (err if isinstance(err, ConfigError) else output_error(out, "--out", err)) from None
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{task.id} ({task.instruction})\n"
              f"{'SUCCESS' if result.success else 'FAILED (' + result.end_reason + ')'}: "
              f"{result.steps} primitives, {result.simulations} simulations, "
              f"{result.feasibility_violations} feasibility violations; "
              f"{summary['demo_wall_time_s']:.0f} s in all.\n"
              f"wrote {out}/: " + ", ".join(files.values()) + ", report.md")
    return 0


def _write(out: Path, task, args, result, first, baseline, frames, video, t0):
    """Every file of the demo directory; returns (files, summary)."""
    from uamcts.agent.cli_args import output_file, write_output_text
    from uamcts.agent.figures import (plot_episode, plot_imagined,
                                      plot_root_uncertainty, plot_trees_side_by_side)

    files = {}
    if video and frames:
        import imageio.v2 as imageio

        with output_file(out / "episode.mp4", "--out") as tmp:
            imageio.mimsave(tmp, frames, fps=15, macro_block_size=1)
        files["video"] = "episode.mp4"
    write_output_text(out / "episode.jsonl",
                 "".join(json.dumps(r.to_dict()) + "\n" for r in result.trace))
    files["trace"] = "episode.jsonl"
    if first is not None:
        pics = [("full: the first decision (prior + shaping + uncertainty)", first.tree)]
        if baseline is not None:
            pics.append(("wm: the same decision without prior or shaping", baseline.tree))
        plot_trees_side_by_side(pics, out / "search_tree.png")
        plot_root_uncertainty(first, out / "root_uncertainty.png",
                              title="the first decision: root actions")
        plot_imagined(first, out / "imagined_rollout.png")
        files.update(tree="search_tree.png", root="root_uncertainty.png",
                     imagined="imagined_rollout.png")
    plot_episode(result.trace, out / "episode.png", title=f"{task.id} seed {args.seed}, full")
    files["episode_plot"] = "episode.png"
    wall = time.perf_counter() - t0
    report = _report(result, files, first, wall)
    write_output_text(out / "report.md", report)
    summary = {**result.to_dict(trace=False), "out": str(out), "files": files,
               "demo_wall_time_s": wall}
    write_output_text(out / "summary.json", json.dumps(summary, indent=2))
    return files, summary


def _f(x) -> str:
    return "  -  " if x is None else f"{x:.2f}"


def _record(agent, frames: list, camera: str, every: int) -> None:
    """Render a frame every ``every`` physics steps of the executor (the video's timeline)."""
    agent.world().set_frame_callback(lambda w: frames.append(w.frame(camera, 480, 320)), every)


def _first_decision(agent, result, seed: int, method: str):
    """Search the first decision of the episode again with another method (imagination only),
    for the goal the agent understood."""
    from uamcts.agent.bindings import KitchenTaskModel
    from uamcts.planner import Planner
    from uamcts.domain.goals import goal_from_dict

    state = agent.initial_state
    if state is None or result.goal is None:
        return None
    cfg = agent.config.replace(method=method).planner_config()
    import numpy as np

    return Planner(cfg).search(state, agent.world_model, None, None,
                               task=KitchenTaskModel(goal_from_dict(result.goal)),
                               rng=np.random.default_rng([int(seed), 104729]))


def _report(result, files: dict, first, wall: float) -> str:
    from uamcts.agent.figures import imagined_line

    from uamcts.domain.goals import describe_goal, goal_from_dict

    understood = ("nothing (not understood)" if result.goal is None else
                  f"`{result.goal['text']}` ({describe_goal(goal_from_dict(result.goal))})")
    lines = [f"# uamcts demo: {result.task}, method {result.method}", "",
             f"Instruction: {result.instruction}", "",
             f"Goal understood ({result.grounder}, confidence {result.goal_confidence:.2f}): "
             f"{understood}; "
             + ("the task's true goal." if result.goal_correct else
                "NOT the task's true goal (judged by the referee on the true one)."), "",
             f"- result: **{'success' if result.success else 'failed (' + result.end_reason + ')'}**",
             f"- executed primitives: {result.steps}; simulations: {result.simulations}; "
             f"feasibility violations: {result.feasibility_violations} {result.violation_kinds or ''}",
             f"- world: {result.world} ({result.layout}, {result.robot}); simulated "
             f"{result.sim_time_s:.0f} s; planning {result.plan_wall_s:.1f} s, execution "
             f"{result.exec_wall_s:.1f} s wall; demo {wall:.0f} s in all",
             "- backends: " + "; ".join(f"{k}: {v}" for k, v in result.backends.items()), ""]
    if "video" in files:
        lines += ["Video: [episode.mp4](episode.mp4)", ""]
    lines += ["## Steps", "",
              "| # | action | outcome | sims | Phi | u_wm | u_vlm | u_pi | P(a) | progress |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result.trace:
        oc = "ok" if r.success else f"{r.violation}: {r.detail}"
        lines.append(f"| {r.step + 1} | {r.action_name} | {oc} | {r.simulations} | {_f(r.phi)} | "
                     f"{r.u_wm:.3f} | {_f(r.u_vlm)} | {_f(r.u_pi)} | {_f(r.prior)} | "
                     f"{r.progress:.2f} |")
    lines += ["", "Progress is the checklist read from physics by the evaluation (privileged, "
              "never shown to the agent).", ""]
    if any(r.belief_errors is not None for r in result.trace):
        lines += ["## What the agent believed, beside what was true", "",
                  "The agent planned from its state estimator (cameras, odometry, memory); the "
                  "referee read the facts from physics. `+f`: believed, but false; `-f`: true, "
                  "but not believed.", "",
                  "| # | action | facts believed wrongly | u_state |", "|---|---|---|---|"]
        for r in result.trace:
            wrong = ", ".join(f"`{d}`" for d in (r.belief_diff or [])[:8])
            more = len(r.belief_diff or []) - 8
            wrong += f" and {more} more" if more > 0 else ""
            lines.append(f"| {r.step + 1} | {r.action_name} | {wrong or 'none'} | {_f(r.u_state)} |")
        lines.append("")
    if first is not None:
        lines += ["## The first decision", "",
                  "![search trees](search_tree.png)", "",
                  "![root actions](root_uncertainty.png)", "",
                  "Imagined principal variation (world model and scorer):", "",
                  "| action | visits | p_success | Phi | u |", "|---|---|---|---|---|"]
        for s in imagined_line(first):
            lines.append(f"| {s['action']} | {s['visits']} | {s['p_success']:.2f} | {s['phi']:.2f} "
                         f"| {s['u']:.3f} |")
        lines += ["", "![imagined rollout](imagined_rollout.png)", ""]
    lines += ["## The episode", "", "![episode](episode.png)", ""]
    return "\n".join(lines)
