"""`uamcts eval-models`: quality report of the progress scorers and action priors.

On the T1-T5 expert trajectories, built from the symbolic domain (facts only): scorer VOC and
MAE against the checklist progress, raw and after per-trajectory isotonic calibration (the
oracle is marked privileged); prior probability mass on the expert's next action, top-1 and
latency. See :mod:`uamcts.models.evaluate`.
"""

from __future__ import annotations

import argparse
import json

from uamcts.errors import ConfigError


def parse_seeds(text: str) -> list[int]:
    """``"0-4"``, ``"0,2,7"``, ``"3"`` or a mix (``"0-2,9"``): the one seed syntax of every command."""
    from uamcts.agent.evaluation import parse_seeds as parse

    return parse(text)


def _names(text: str) -> list[str]:
    return [n.strip() for n in str(text).split(",") if n.strip()]


def _options(text: str | None, flag: str) -> dict:
    from uamcts.agent.cli_args import json_object

    value = json_object(text, flag, "{name: {option: value}}")
    if not all(isinstance(v, dict) for v in value.values()):
        raise ConfigError(f"{flag} must be JSON {{name: {{option: value}}}}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.models.evaluate import DEFAULT_PRIORS, DEFAULT_SCORERS

    parser.add_argument("--priors", default=",".join(DEFAULT_PRIORS), metavar="A,B",
                        help="priors to evaluate (default: %(default)s; embedding is skipped with a "
                             "note if its package is missing; openai, hf, llamacpp only when named)")
    parser.add_argument("--scorers", default=",".join(DEFAULT_SCORERS), metavar="A,B",
                        help="progress scorers to evaluate (default: %(default)s)")
    parser.add_argument("--seeds", default="0-4", help="initial-condition seeds per task (default 0-4)")
    parser.add_argument("--layout", default="galley", help="kitchen layout (default galley)")
    parser.add_argument("--prior-options", default=None, metavar="JSON",
                        help='constructor options per prior, e.g. \'{"openai": {"base_url": "...", "model": "..."}}\'')
    parser.add_argument("--scorer-options", default=None, metavar="JSON",
                        help='constructor options per scorer, e.g. \'{"oracle": {"seed": 1}}\'')
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.models.evaluate import evaluate_models, summary_lines

    result = evaluate_models(
        _names(args.priors),
        _names(args.scorers),
        parse_seeds(args.seeds),
        args.layout,
        prior_options=_options(args.prior_options, "--prior-options"),
        scorer_options=_options(args.scorer_options, "--scorer-options"),
        progress=not args.no_progress,
    )
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print("\n".join(summary_lines(result)))
    return 0
