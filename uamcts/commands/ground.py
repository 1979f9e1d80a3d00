"""`uamcts ground TEXT`: the goal an instruction is understood to ask for.

Prints the goal in the literal form (``--goal`` reads it back), in English, the grounder's
confidence and whether it is understood; exits 2 when it is not (with the reason and the nearest
goals the text could mean). ``--task T --seed S`` grounds on that episode's first observation
("everything on the table" names what is there).
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import SEED_HELP, seed_arg
    from uamcts.agent.instructions import add_language_arguments

    parser.add_argument("text", metavar="TEXT", help="the instruction")
    add_language_arguments(parser, goal=False)
    parser.add_argument("--task", default=None,
                        help="ground on this task's first observation (T1-T5 or <suite>/<id>)")
    parser.add_argument("--seed", type=seed_arg(), default=0, help=f"its seed, {SEED_HELP} (default: 0)")
    parser.add_argument("--layout", default="galley", help="its layout (default: galley)")
    parser.add_argument("--json", action="store_true", help="print the grounding as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.instructions import grounder_settings, initial_observation
    from uamcts.errors import ConfigError
    from uamcts.models.grounders import make_grounder, nearest_goals
    from uamcts.models.grounders.base import NotUnderstoodError
    from uamcts.domain.initial import check_layout
    from uamcts.domain.tasks import get_task

    if not args.text.strip():
        raise ConfigError(f"TEXT must not be empty, got {args.text!r}")
    check_layout(args.layout)
    name, options = grounder_settings(args)
    facts = None
    if args.task is not None:
        facts = initial_observation(get_task(args.task), args.layout, args.seed)
    with make_grounder(name, **options) as grounder:
        g = grounder.ground(args.text, facts)
        ok = g.understood(grounder.threshold)
        out = {**g.to_dict(), "understood": ok, "threshold": grounder.threshold,
               "instruction": args.text}
        if not ok:
            out["nearest"] = nearest_goals(args.text)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0 if ok or args.force else 2
    if not ok and not args.force:
        raise NotUnderstoodError(args.text, g, out["nearest"])
    print(f"goal:        {out['goal']['text'] if out['goal'] else '(none)'}")
    print(f"in words:    {out['description'] or '(nothing)'}")
    print(f"confidence:  {g.confidence:.2f} ({name}; understood at >= {grounder.threshold:.2f})")
    if g.reason:
        print(f"note:        {g.reason}")
    return 0
