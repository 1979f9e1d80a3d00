"""`uamcts plan`: one planning episode of the closed-loop agent."""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import add_agent_arguments

    parser.add_argument("--task", default="T1", help="task id (default: T1)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument("--instruction", default=None, metavar="TEXT",
                        help="replace the task's text for the prior and the scorer "
                             "(success is still judged by the task)")
    add_agent_arguments(parser)
    parser.add_argument("--trace", action="store_true", help="include the per-step trace in the JSON")
    parser.add_argument("--out", default=None, metavar="FILE.jsonl",
                        help="also write the step trace here, one JSON object per line")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent import Agent
    from uamcts.agent.cli_args import agent_config, check_world_model
    from uamcts.scenes.tasks import get_task

    task = get_task(args.task)
    config = agent_config(args)
    check_world_model(config.world_model)
    if args.instruction is not None and not args.instruction.strip():
        from uamcts.errors import ConfigError

        raise ConfigError("--instruction must not be empty")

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
    if args.out:
        from pathlib import Path

        from uamcts.agent.evaluation import write_atomic

        write_atomic(Path(args.out), "".join(json.dumps(r.to_dict()) + "\n" for r in result.trace))
    out = result.to_dict(trace=args.trace)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{result.task} seed {result.seed} [{result.method}, {result.world}]: "
              f"{'success' if result.success else 'failed (' + result.end_reason + ')'} in "
              f"{result.steps} steps, {result.simulations} simulations, "
              f"{result.feasibility_violations} feasibility violations, {result.wall_time_s:.1f} s")
        print(f"  backends: {result.backends}")
    return 0
