"""`uamcts report DIR`: the tables and plots of an eval directory from what it holds now.

A sweep writes its report when it finishes; one that was stopped (killed, out of time) leaves
only ``results.jsonl``. This renders ``table.md``, ``table.csv`` and the plots from the finished
episodes without running any, and says how many of the planned ones (``config.json``) are
missing. Resuming is still ``uamcts eval`` with the same arguments.

A folder kept under ``benchmarks/results/`` holds ``results.jsonl.gz`` instead: it is read, and
nothing is written into it unless ``--out`` names where the report goes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", metavar="DIR", help="a directory written by uamcts eval")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--out", default=None, metavar="OUT",
                        help="write table.md, table.csv and the plots here (default: DIR itself; "
                             "a kept folder with results.jsonl.gz only is never written to, so "
                             "without --out its summary is printed and nothing written)")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.config import METHODS
    from uamcts.agent.evaluation import RESULTS, episode_key, read_rows
    from uamcts.agent.metrics import fallback_table, ordering_pairs, table
    from uamcts.agent.report import backends_summary, code_counts, print_summary, write_report
    from uamcts.errors import ConfigError

    if not args.dir.strip():  # Path("") is the working directory: never what was meant
        raise ConfigError(f"DIR must name a directory written by `uamcts eval --out DIR`, got {args.dir!r}")
    out = Path(args.dir)
    kept = not (out / RESULTS).is_file() and (out / (RESULTS + ".gz")).is_file()
    target = None
    if args.out is not None:
        if not args.out.strip():
            raise ConfigError(f"--out must name a directory, got {args.out!r}")
        target = Path(args.out)
        if target.exists() and not target.is_dir():
            raise ConfigError(f"--out {target}: exists and is not a directory")
    elif not kept:
        target = out
    # read only: lines that are no row are skipped with one warning, the file left as it is
    # (a sweep may be appending to it; the next `uamcts eval` sets them aside)
    config = _config(out) if out.is_dir() else None
    rows = read_rows(out)
    canonical = [r for r in rows if not r.get("reworded_instruction")]
    if config is not None:
        tasks, methods, seeds = config["tasks"], config["methods"], config["seeds"]
        hashes = config["config_hash"]
        # the rows of this configuration: a directory may also hold episodes of an earlier one
        canonical = [r for r in canonical if hashes.get(r["method"]) == r["config_hash"]]
        planned = [(t, m, s) for s in seeds for t in tasks for m in methods]
        have = {episode_key(r["task"], r["method"], r["seed"], r["config_hash"]) for r in canonical}
        missing = [f"{t}_{m}_{s}" for t, m, s in planned
                   if episode_key(t, m, s, hashes[m]) not in have]
        command = config.get("command", "?")
    else:
        tasks = sorted({r["task"] for r in canonical})
        methods = [m for m in METHODS if any(r["method"] == m for r in canonical)]
        planned, missing, command = None, [], "? (no config.json)"
    if not canonical:
        raise ConfigError(f"{out}: {RESULTS} holds no finished episode of this configuration")
    finished = len(canonical)
    planned_n = finished + len(missing) if planned is not None else finished
    header = (f"# Table I reproduction\n\nCommand: `{command}`  \n"
              f"Report of {out} (`uamcts report`): {finished} of {planned_n} planned episodes "
              f"finished" + (f", {len(missing)} missing (resume with the command above)"
                             if missing else "") + "  \n"
              f"Backends: {backends_summary(canonical)}  \nCode: {code_counts(canonical)}")
    summary = {"out": str(out), "finished": finished, "planned": planned_n,
               "missing": missing, "table": table(canonical, tasks, methods),
               "paired": ordering_pairs(canonical, methods),
               "fallbacks": fallback_table(canonical, tasks, methods)}
    if target is None:  # a kept folder, and no --out: print, write nothing
        from uamcts.agent.report import finite, render_table_md

        if args.json:
            print(json.dumps(finite(summary), indent=2))
        else:
            print(render_table_md(canonical, tasks, methods, header))
            print("(a kept folder: nothing written; --out DIR writes the report there)")
        return 0
    target.mkdir(parents=True, exist_ok=True)
    paths = write_report(canonical, tasks, methods, target, header)
    print_summary(summary, target, paths, as_json=args.json)
    return 0


def _config(out: Path) -> dict | None:
    from uamcts.errors import ConfigError

    path = out / "config.json"
    if not path.is_file():
        return None
    try:
        config = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(f"{path}: not readable JSON ({err})") from None
    needed = ("tasks", "methods", "seeds", "config_hash")
    if not isinstance(config, dict) or any(k not in config for k in needed):
        raise ConfigError(f"{path}: not an eval configuration (needs {', '.join(needed)})")
    return config
