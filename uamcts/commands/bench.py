"""`uamcts bench`: measure speed, section by section (planner, kitchen, skills, world model).

Prints a table, or with ``--json`` one flat JSON object of every figure plus ``"meta"`` (machine,
versions, MUJOCO_GL, timestamp, which sections ran, were skipped and why, or failed). Progress goes
to stderr. Exit code 0 when every requested section ran or was skipped, 1 when one failed, 2 for
bad input (an unknown section name lists the valid ones).
"""

from __future__ import annotations

import argparse
import json
import sys

from uamcts.errors import ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.benchmarks import SECTIONS

    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--quick", action="store_true",
                        help="small repeat counts (CI smoke test; figures are rougher)")
    parser.add_argument("--only", action="append", default=None, metavar="SECTION[,SECTION]",
                        help=f"run only these sections (repeatable; valid: {', '.join(SECTIONS)})")
    parser.add_argument("--out", default=None, metavar="FILE.json",
                        help="also write the JSON object to this file (missing parent directories are "
                             "created)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def run(args: argparse.Namespace) -> int:
    from uamcts.benchmarks import format_table, resolve_sections, run_benchmarks

    from uamcts.agent.cli_args import check_output_file, write_output_text

    for item in args.only or ():
        if not str(item).replace(",", "").strip():
            raise ConfigError(f"--only must name at least one section, got {item!r}")
    sections = resolve_sections(args.only)  # unknown name -> UnknownNameError -> exit 2
    out = None if args.out is None else check_output_file(args.out, "--out", suffix=".json")

    def progress(line: str) -> None:
        if not args.quiet:
            print(f"bench: {line}", file=sys.stderr, flush=True)

    result = run_benchmarks(sections, quick=args.quick, progress=progress)
    obj = result.to_json()
    if args.json:
        print(json.dumps(obj, indent=1))
    else:
        print(format_table(result))
    if out is not None:  # after the figures are printed: a failed write does not lose them
        write_output_text(out, json.dumps(obj, indent=1) + "\n")
    for name, err in result.errors.items():
        print(f"uamcts bench: section {name}: {err}", file=sys.stderr)
    return 0 if result.ok else 1
