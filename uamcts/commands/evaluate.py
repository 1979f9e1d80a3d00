"""`uamcts eval`: Table I over tasks, methods and seeds, resumable, in parallel.

A name given twice (``--tasks T1,T1``) runs once: the list is de-duplicated in its order, with a
note on stderr (an episode is named by its task, method and seed, so a second copy could only
be skipped). ``--workers`` with ``--ray`` is ignored, with a note: Ray places the episodes on the
CPUs it has. The output directory is checked before anything runs (an existing file, a place
that cannot be written: one line, exit 2) and locked for the whole sweep
(:mod:`uamcts.agent.dirlock`: a second eval on it exits 2 at once, naming the holder's pid).
What is written there is redacted (:func:`uamcts.agent.redact.redact`).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import add_agent_arguments

    parser.add_argument("--tasks", default=None,
                        help="comma-separated task ids (default: T1-T5, or every task of --suite; "
                             "with --suite, ids of that suite)")
    parser.add_argument("--suite", default=None, metavar="NAME|FILE.json",
                        help="run a suite's tasks instead of T1-T5: the shipped 'unseen' "
                             "(compositional tasks nobody trained on) or a file of "
                             '{"id", "instruction", "goal": [...], "tidy": true} entries')
    parser.add_argument("--rewordings", action="store_true",
                        help="also run every episode with each shipped rewording of its task "
                             "(a suite's own; domain/suites/table1_rewordings.json for T1-T5); "
                             "reported separately")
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
    from uamcts.agent.instructions import add_language_arguments

    add_language_arguments(parser, goal=False)
    try:
        parser.add_argument("--strict-backends", action="store_true",
                            help="a backend that falls back (failed endpoint, garbage answer, open "
                                 "circuit breaker) ends its episode as a backend_error row instead")
    except argparse.ArgumentError:
        pass  # the shared agent arguments have it already
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    from uamcts.agent.cli_args import (CAPS, agent_config, check_output_dir, check_world_model,
                                       parse_seeds)
    from uamcts.agent.config import METHODS
    from uamcts.agent.dirlock import LOCK, hold_directory
    from uamcts.agent.evaluation import RESULTS, connect_ray, make_specs
    from uamcts.errors import ConfigError, UnknownNameError
    from uamcts.domain.tasks import get_task

    from uamcts.domain.suites import load_suite

    if args.suite is not None:
        suite_tasks = load_suite(args.suite)
        prefix = suite_tasks[0].id.rpartition("/")[0]
        if args.tasks is None:
            tasks = [st.id for st in suite_tasks]
        else:
            tasks = _distinct([t.strip() if "/" in t else f"{prefix}/{t.strip()}"
                               for t in args.tasks.split(",") if t.strip()], "--tasks")
    else:
        suite_tasks = ()
        given = "T1,T2,T3,T4,T5" if args.tasks is None else args.tasks
        tasks = _distinct([t.strip() for t in given.split(",") if t.strip()], "--tasks")
    for t in tasks:
        get_task(t)
    methods = _distinct([m.strip() for m in args.methods.split(",") if m.strip()], "--methods")
    for m in methods:
        if m not in METHODS:
            raise UnknownNameError("method", m, METHODS)
    if not tasks or not methods:
        raise ConfigError("--tasks and --methods must name at least one task and one method")
    if args.seeds is not None and args.episodes is not None:
        raise ConfigError("give --episodes or --seeds, not both")
    if args.seeds is not None:
        seeds = parse_seeds(args.seeds)  # bounded: 0-99999999 is refused before any list is made
    else:
        n = 10 if args.episodes is None else args.episodes
        if n < 1:
            raise ConfigError(f"--episodes must be >= 1, got {n}")
        if n > CAPS["episodes"]:
            raise ConfigError(f"--episodes must be at most {CAPS['episodes']}, got {n}")
        seeds = list(range(n))
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {workers}")
    if workers > CAPS["workers"]:
        raise ConfigError(f"--workers must be at most {CAPS['workers']}, got {workers}")
    reworded = None
    if args.rewordings and args.reworded:
        raise ConfigError("give --reworded FILE or --rewordings, not both")
    if args.reworded:
        try:
            reworded = json.loads(Path(args.reworded).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"--reworded {args.reworded}: not a readable JSON file ({err})") from None
        if not isinstance(reworded, dict) or not all(
                isinstance(v, str) or (isinstance(v, list) and v and all(isinstance(x, str) for x in v))
                for v in reworded.values()):
            raise ConfigError("--reworded must be a JSON object {task id: instruction text} (or "
                              "a list of texts)")
        for t, texts in reworded.items():
            get_task(t)
            for text in [texts] if isinstance(texts, str) else texts:
                if not text.strip():
                    # as `uamcts plan --instruction ""` refuses: an empty instruction would fall
                    # back to the task's own text and be reported as a rewording
                    raise ConfigError(f"--reworded {args.reworded}: the instruction for {t} is empty")
        # a file may hold rewordings of more tasks than this sweep runs (T1-T5 and a suite's)
        reworded = {t: v for t, v in reworded.items() if t in tasks}
    if args.rewordings:
        reworded = _shipped_rewordings(tasks, suite_tasks)
        if not reworded:
            raise ConfigError("--rewordings: none of the tasks has a shipped rewording")
    # before any work: an existing file, a place no file can be created (/proc), a non-empty
    # directory that holds no sweep (--out . would scatter the report among other files); a
    # sweep that has only taken its lock yet is one (the lock then names it)
    out = check_output_dir(args.out, "--out",
                           must_be_empty_or_resumable=(RESULTS, "config.json", LOCK))
    from uamcts.agent.instructions import with_grounder

    base = with_grounder(agent_config(args, method=methods[0]), args)
    if getattr(args, "strict_backends", False) and not base.strict_backends:
        base = base.replace(strict_backends=True)
    for m in methods:
        base.replace(method=m)  # validates every method's config before anything runs
    check_world_model(base.world_model)
    if args.ray is not None:
        if args.workers is not None:
            print("uamcts eval: note: --workers is ignored with --ray (Ray runs one episode per "
                  "CPU it has)", file=sys.stderr)
        connect_ray(args.ray)  # an unreachable address fails here, before any episode
    # after the cheap checks: grounding may load a language model (seconds)
    _check_understood(base, tasks, reworded, seeds[0], args.force)

    specs = make_specs(tasks, methods, seeds, reworded)
    with ExitStack() as held:
        try:  # the whole sweep, from config.json on: a second eval here stops before writing
            held.enter_context(hold_directory(out))
        except OSError as err:  # made unwritable since the check, or a full disk
            raise ConfigError(f"--out {out}: cannot create or write the directory ({err})") from None
        return _run_locked(args, out, specs, tasks, methods, seeds, workers, reworded, base)


def _run_locked(args, out, specs, tasks, methods, seeds, workers, reworded, base) -> int:
    from uamcts.agent.evaluation import append_line, sweep, write_atomic
    from uamcts.agent.metrics import (fallback_table, grounding_line, grounding_table,
                                      ordering_pairs, table)
    from uamcts.agent.redact import redact
    from uamcts.agent.report import backends_summary, code_counts, print_summary, write_report
    from uamcts.provenance import code_version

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
    # the hashes above are of the real configuration; only what is written is redacted
    resolved = redact(resolved)
    write_atomic(out / "config.json", json.dumps(resolved, indent=2, default=str))
    append_line(out / "invocations.jsonl", redact({
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": resolved["command"], "code": resolved["code"], "machine": resolved["machine"]}))
    t0 = time.perf_counter()
    report = sweep(base, specs, out, workers=workers, use_ray=args.ray is not None,
                   ray_address=args.ray, progress=not args.no_progress)
    rows = report.rows
    canonical = [r for r in rows if not r.get("reworded_instruction")]
    title = f"Suite {args.suite}" if args.suite else "Table I reproduction"
    header = (f"# {title}\n\nCommand: `{resolved['command']}`  \n"
              f"World: {base.world}; layout {base.layout}; robot {base.robot}; backends: "
              f"{backends_summary(canonical)}  \nEpisodes run now: {report.ran}, resumed: {report.skipped}; "
              f"this run took {time.perf_counter() - t0:.0f} s on {os.cpu_count()} CPU cores.  \n"
              f"Code: {code_counts(canonical)}  \n"
              f"Goals understood: {grounding_line(canonical)}")
    paths = write_report(canonical, tasks, methods, out, header)
    summary = {"out": str(out), "ran": report.ran, "skipped": report.skipped,
               "wall_time_s": report.wall_time_s,
               "table": table(canonical, tasks, methods),
               "paired": ordering_pairs(canonical, methods),
               "fallbacks": fallback_table(canonical, tasks, methods),
               "grounding": grounding_table(canonical)}
    if reworded:
        rw = [r for r in rows if r.get("reworded_instruction")]
        summary["reworded_table"] = table(rw, [t for t in tasks if t in reworded], methods)
        summary["reworded_grounding"] = grounding_table(rw)
        from uamcts.agent.report import render_table_md

        write_atomic(out / "table_reworded.md",
                     redact(render_table_md(rw, [t for t in tasks if t in reworded], methods,
                                            "# Reworded instructions")))
    print_summary(summary, out, paths, as_json=args.json)
    return 0


def _shipped_rewordings(tasks, suite_tasks) -> dict[str, list[str]]:
    from uamcts.models.grounders.evaluation import TABLE1_REWORDINGS

    out: dict[str, list[str]] = {st.id: list(st.rewordings) for st in suite_tasks if st.rewordings}
    if TABLE1_REWORDINGS.is_file():
        for t, texts in json.loads(TABLE1_REWORDINGS.read_text()).items():
            out.setdefault(t, list(texts))
    return {t: v for t, v in out.items() if t in tasks}


def _check_understood(config, tasks, reworded, seed: int, force: bool) -> None:
    """Every instruction of the sweep grounded on its task's first observation before any
    episode: one not understood exits 2 (naming it) unless ``--force``; with ``--force`` its
    episodes run and count as the agent understood them."""
    from uamcts.agent.instructions import check_understood, initial_observation
    from uamcts.models.grounders import make_grounder
    from uamcts.domain.tasks import get_task

    with make_grounder(config.grounder, **config.grounder_options) as grounder:
        for t in tasks:
            task = get_task(t)
            extra = (reworded or {}).get(t, [])
            texts = [task.instruction] + ([extra] if isinstance(extra, str) else list(extra))
            facts = initial_observation(task, config.layout, seed)
            for text in texts:
                check_understood(grounder, text, facts, force=force)


def _distinct(names: list[str], flag: str) -> list[str]:
    """``names`` once each, in their order; a note on stderr names the repeats."""
    seen: dict[str, int] = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    repeated = [n for n, k in seen.items() if k > 1]
    if repeated:
        print(f"uamcts eval: note: {flag} names {', '.join(repeated)} more than once; each runs "
              "once", file=sys.stderr)
    return list(seen)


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
            out += [flag, shlex.quote(str(_redacted_json(value)))]
    return out


def _redacted_json(value):
    """A JSON option's text with its secrets redacted as data (the text form is redacted
    again, with the whole command, by :func:`uamcts.agent.redact.redact`)."""
    from uamcts.agent.redact import redact

    if isinstance(value, str) and value.lstrip().startswith("{"):
        try:
            parsed = json.loads(value)
        except json.JSONDecodeError:
            return value
        cleaned = redact(parsed)
        return value if cleaned == parsed else json.dumps(cleaned)
    return value
