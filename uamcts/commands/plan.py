"""`uamcts plan`: one planning episode of the closed-loop agent."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import SEED_HELP, add_agent_arguments, seed_arg

    parser.add_argument("--task", default=None,
                        help="task id: T1-T5 or <suite>/<id> (default: T1, or with --instruction "
                             "alone the goal the instruction asks for)")
    parser.add_argument("--seed", type=seed_arg(), default=0,
                        help=f"episode seed, {SEED_HELP} (default: 0)")
    parser.add_argument("--instruction", default=None, metavar="TEXT",
                        help="what the agent is told (default: the task's text); it plans for the "
                             "goal its grounder reads from it. With --task the task's goal judges "
                             "success; without, the goal read (self-judged) or --goal")
    add_agent_arguments(parser)
    from uamcts.agent.instructions import add_language_arguments

    add_language_arguments(parser)
    parser.add_argument("--trace", action="store_true", help="include the per-step trace in the JSON")
    parser.add_argument("--out", default=None, metavar="FILE.jsonl",
                        help="also write the step trace here, one JSON object per line")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent import Agent
    from uamcts.agent.cli_args import (agent_config, check_output_file, check_world_model,
                                       write_output_text)
    from uamcts.agent.instructions import (check_understood, episode_task, initial_observation,
                                           with_grounder)
    from uamcts.models.grounders import make_grounder

    config = with_grounder(agent_config(args), args)
    check_world_model(config.world_model)
    if args.out is not None:  # before the episode: a bad path must not cost one
        check_output_file(args.out, "--out")
    grounder = make_grounder(config.grounder, **config.grounder_options)
    chosen = episode_task(args, grounder)
    task = chosen.task
    told = args.instruction or task.instruction
    grounding = check_understood(grounder, told, initial_observation(task, config.layout, args.seed),
                                 force=args.force)
    if not args.json:
        print(f"understood ({grounding.grounder}, confidence {grounding.confidence:.2f}): "
              f"{_goal_line(grounding)}", flush=True)

    def show(rec, _world) -> None:
        if not args.json:
            mark = "ok" if rec.success else f"FAILED ({rec.violation}: {rec.detail})"
            print(f"  {rec.step + 1:2d}. {rec.action_name:26s} {mark:40s} "
                  f"{rec.simulations:3d} sims  progress {rec.progress:.2f}", flush=True)

    agent = Agent(config)
    try:
        result = agent.run_episode(task, args.seed, instruction=args.instruction, on_step=show)
    finally:
        agent.close()
    out = result.to_dict(trace=args.trace)
    out["judged"] = chosen.judged
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{result.task} seed {result.seed} [{result.method}, {result.world}]: "
              f"{'success' if result.success else 'failed (' + result.end_reason + ')'} in "
              f"{result.steps} steps, {result.simulations} simulations, "
              f"{result.feasibility_violations} feasibility violations, {result.wall_time_s:.1f} s")
        print(f"  backends: {result.backends}")
        if chosen.judged != "task":
            print(f"  judged: {chosen.judged} (the referee's goal: "
                  f"{'the goal read from the instruction' if chosen.judged == 'self-judged' else '--goal'})")
    if args.out is not None:  # after the result is printed: a failed write does not lose it
        write_output_text(args.out, "".join(json.dumps(r.to_dict()) + "\n" for r in result.trace))
    return 0


def _goal_line(grounding) -> str:
    from uamcts.domain.goals import describe_goal, format_goal

    if grounding.goal is None:
        return "no goal"
    return f"{format_goal(grounding.goal)}  ({describe_goal(grounding.goal)})"
