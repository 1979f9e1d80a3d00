"""`uamcts trend DIR [DIR ...] --by KEY`: sweeps that differ in one setting, side by side.

Each DIR is a directory written by `uamcts eval`; the setting's value is read from its
config.json (KEY dotted, as in the agent's config: `prior_options.mix`, `num_simulations`,
`scorer_options.temperature`). Prints a Markdown table (success [95% interval] / simulations
per success / violations per method at each value, and the exact McNemar test of the paper's
ordering pairs); `--out DIR` also writes trend.md, trend.json and trend.png there:

    uamcts trend DIR_MIX_0.95 DIR_MIX_0.96 DIR_MIX_0.98 --by prior_options.mix --out DIR

Reads the sweeps only; writes nothing but what `--out` names.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="directories written by uamcts eval")
    parser.add_argument("--by", required=True, metavar="KEY",
                        help="the setting the sweeps differ in, dotted as in the agent's config "
                             "(prior_options.mix, num_simulations, ...)")
    parser.add_argument("--methods", default=None, metavar="M1,M2",
                        help="only these methods (default: every method the sweeps ran)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="also write trend.md, trend.json and trend.png to DIR")
    parser.add_argument("--json", action="store_true", help="print the trend as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.config import METHODS
    from uamcts.agent.evaluation import read_rows, write_atomic
    from uamcts.agent.report import finite
    from uamcts.agent.trend import (check_setting_key, plot_trend, render_trend_md,
                                    setting_value, trend)
    from uamcts.errors import ConfigError, UnknownNameError

    methods = None
    if args.methods:
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        for m in methods:
            if m not in METHODS:
                raise UnknownNameError("method", m, METHODS)
    check_setting_key(args.by)  # before any directory is read: a typo is no "same value" twice
    if args.out is not None:
        from uamcts.agent.cli_args import check_output_dir

        check_output_dir(args.out, "--out")
    points = []
    for d in map(Path, args.dirs):
        rows = read_rows(d)
        config_path = d / "config.json"
        try:
            config = json.loads(config_path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"{config_path}: cannot read the sweep's configuration ({err}); "
                              "each DIR must be a directory written by `uamcts eval --out DIR`") from None
        try:
            value = setting_value(config, args.by)
        except UnknownNameError:
            raise
        except ValueError as err:
            raise ConfigError(f"{d}: {err}") from None
        points.append((value, rows))
    try:
        result = trend(points, methods)
    except ValueError as err:
        raise ConfigError(f"{err}; give one sweep per value of --by {args.by}") from None
    text = render_trend_md(result, args.by, [str(d) for d in args.dirs])
    payload = finite({"by": args.by, "dirs": list(args.dirs), **result})
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / "trend.md", text)
        write_atomic(out / "trend.json", json.dumps(payload, indent=2) + "\n")
        plot_trend(result, args.by, out / "trend.png")
    if args.json:
        print(json.dumps(payload, indent=2))
    else:
        print(text, end="")
        if args.out:
            print(f"wrote {Path(args.out) / 'trend.md'}, trend.json, trend.png")
    return 0
