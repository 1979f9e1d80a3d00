"""`uamcts eval`: Table I over tasks, methods and seeds, resumable, in parallel."""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import time
from datetime import datetime, timezone
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import add_agent_arguments

    parser.add_argument("--tasks", default="T1,T2,T3,T4,T5", help="comma-separated task ids")
    parser.add_argument("--methods", default="wm,wm+vlm,wm+llm,full",
                        help="comma-separated methods (default: all four of Table I)")
    parser.add_argument("--episodes", type=int, default=None,
                        help="episodes per task and method: seeds 0..N-1 (default 10)")
    parser.add_argument("--seeds", default=None, help="seed range instead of --episodes, e.g. 0-9")
    parser.add_argument("--out", required=True, metavar="DIR", help="results directory (resumable)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: the number of CPU cores)")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run the episodes as Ray tasks: a local Ray on loopback, or ADDRESS")
    parser.add_argument("--reworded", default=None, metavar="FILE.json",
                        help="also run every episode with the reworded instruction of its task "
                             "({task: text}); reported separately")
    add_agent_arguments(parser, method=False)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import agent_config, check_world_model
    from uamcts.agent.config import METHODS
    from uamcts.agent.evaluation import (
        append_line, connect_ray, make_specs, parse_seeds, sweep, write_atomic,
    )
    from uamcts.agent.metrics import ordering_pairs, table
    from uamcts.agent.report import backends_summary, code_counts, print_summary, write_report
    from uamcts.errors import ConfigError, UnknownNameError
    from uamcts.provenance import code_version
    from uamcts.scenes.tasks import get_task

    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    for t in tasks:
        get_task(t)
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    for m in methods:
        if m not in METHODS:
            raise UnknownNameError("method", m, METHODS)
    if not tasks or not methods:
        raise ConfigError("--tasks and --methods must name at least one task and one method")
    if args.seeds is not None and args.episodes is not None:
        raise ConfigError("give --episodes or --seeds, not both")
    if args.seeds is not None:
        seeds = parse_seeds(args.seeds)
    else:
        n = 10 if args.episodes is None else args.episodes
        if n < 1:
            raise ConfigError(f"--episodes must be >= 1, got {n}")
        seeds = list(range(n))
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    reworded = None
    if args.reworded:
        try:
            reworded = json.loads(Path(args.reworded).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"--reworded {args.reworded}: not a readable JSON file ({err})") from None
        if not isinstance(reworded, dict) or not all(isinstance(v, str) for v in reworded.values()):
            raise ConfigError("--reworded must be a JSON object {task id: instruction text}")
        for t in reworded:
            get_task(t)
    base = agent_config(args, method=methods[0])
    for m in methods:
        base.replace(method=m)  # validates every method's config before anything runs
    check_world_model(base.world_model)
    if args.ray is not None:
        connect_ray(args.ray)  # an unreachable address fails here, before any episode

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    specs = make_specs(tasks, methods, seeds, reworded)
    resolved = {
        "command": "uamcts eval " + " ".join(_argv(args)),
        "tasks": tasks, "methods": methods, "seeds": seeds, "workers": workers,
        "ray": args.ray, "reworded": reworded,
        "agent": {m: base.replace(method=m).to_dict() for m in methods},
        "config_hash": {m: base.replace(method=m).config_hash() for m in methods},
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version()},
        "code": code_version(),
    }
    write_atomic(out / "config.json", json.dumps(resolved, indent=2, default=str))
    append_line(out / "invocations.jsonl", {
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": resolved["command"], "code": resolved["code"], "machine": resolved["machine"]})
    t0 = time.perf_counter()
    report = sweep(base, specs, out, workers=workers, use_ray=args.ray is not None,
                   ray_address=args.ray, progress=not args.no_progress)
    rows = report.rows
    canonical = [r for r in rows if not r.get("reworded_instruction")]
    header = (f"# Table I reproduction\n\nCommand: `{resolved['command']}`  \n"
              f"World: {base.world}; layout {base.layout}; robot {base.robot}; backends: "
              f"{backends_summary(canonical)}  \nEpisodes run now: {report.ran}, resumed: {report.skipped}; "
              f"this run took {time.perf_counter() - t0:.0f} s on {os.cpu_count()} CPU cores.  \n"
              f"Code: {code_counts(canonical)}")
    paths = write_report(canonical, tasks, methods, out, header)
    summary = {"out": str(out), "ran": report.ran, "skipped": report.skipped,
               "wall_time_s": report.wall_time_s,
               "table": table(canonical, tasks, methods),
               "paired": ordering_pairs(canonical, methods)}
    if reworded:
        rw = [r for r in rows if r.get("reworded_instruction")]
        summary["reworded_table"] = table(rw, [t for t in tasks if t in reworded], methods)
        from uamcts.agent.report import render_table_md

        write_atomic(out / "table_reworded.md",
                     render_table_md(rw, [t for t in tasks if t in reworded], methods,
                                     "# Reworded instructions"))
    print_summary(summary, out, paths, as_json=args.json)
    return 0


def _argv(args) -> list[str]:
    """The command line that reproduces this sweep, rebuilt from the parsed arguments."""
    out = []
    for name, value in sorted(vars(args).items()):
        if name.startswith("_") or name in ("command", "json", "no_progress") or value is None:
            continue
        flag = "--" + name.replace("_", "-")
        if value is True:
            out.append(flag)
        elif value is not False:
            out += [flag, shlex.quote(str(value))]
    return out
