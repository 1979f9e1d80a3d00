"""`uamcts compare DIR_A DIR_B`: two eval directories, episode by episode.

Says whether the episodes both hold had the same outcomes (success, end reason, steps,
simulations, violations and their kinds, simulated time), lists those that differ and those
only one side has, and sums each method's wall times on both sides. For checking that a change
meant to keep results (a faster step loop, another machine) kept them, and what it saved:

    uamcts compare runs/table1_before runs/table1_after
    uamcts compare runs/a runs/b --json --fail-on-difference   # exit 1 on any difference
    uamcts compare benchmarks/results/table1 runs/my_table1  # against the shipped rows
    uamcts compare benchmarks/results/table1 runs/my_table1 --sim-time-tolerance 5  # another CPU

Reads only; nothing is written unless ``--out FILE`` names where the Markdown goes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir_a", metavar="DIR_A", help="a directory written by uamcts eval")
    parser.add_argument("dir_b", metavar="DIR_B", help="another one")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.add_argument("--fail-on-difference", action="store_true",
                        help="exit 1 if a matched episode differs, or none matched")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="also write the Markdown comparison to FILE")
    parser.add_argument("--sim-time-tolerance", type=float, default=0.0, metavar="SECONDS",
                        help="count simulated times this close as the same (default 0: exactly; "
                             "another CPU's kernels move a motion's end by a few steps)")
    parser.add_argument("--max-listed", type=int, default=20, metavar="N",
                        help="differing episodes listed in the Markdown (default 20; --json lists all)")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_file
    from uamcts.agent.compare import compare_rows, render_comparison
    from uamcts.agent.evaluation import read_rows, write_atomic
    from uamcts.agent.report import finite
    from uamcts.errors import ConfigError

    if args.max_listed < 0:
        raise ConfigError(f"--max-listed must be 0 or more, got {args.max_listed}")
    tolerance = args.sim_time_tolerance
    if not (tolerance >= 0 and tolerance != float("inf")):
        raise ConfigError(f"--sim-time-tolerance must be a finite number of seconds, 0 or more; got {tolerance}")
    if args.out is not None:
        check_output_file(args.out, "--out")  # before the rows are read
    a, b = Path(args.dir_a), Path(args.dir_b)
    result = compare_rows(read_rows(a), read_rows(b), sim_time_tolerance=tolerance)
    text = render_comparison(result, str(a), str(b), max_listed=args.max_listed)
    if args.out:
        write_atomic(Path(args.out), text)
    if args.json:
        print(json.dumps(finite({"a": str(a), "b": str(b), **result}), indent=2))
    else:
        print(text, end="")
    if args.fail_on_difference and (result["different"] or not result["matched"]):
        return 1
    return 0
