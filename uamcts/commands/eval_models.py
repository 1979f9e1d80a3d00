"""`uamcts eval-models`: quality report of the progress scorers and action priors.

On the T1-T5 expert trajectories, built from the symbolic domain (facts only): scorer VOC and
MAE against the checklist progress, raw and after per-trajectory isotonic calibration (the
oracle is marked privileged); prior probability mass on the expert's next action, top-1 and
latency. See :mod:`uamcts.models.quality`.
"""

from __future__ import annotations

import argparse
import json

from uamcts.errors import ConfigError


def parse_seeds(text: str) -> list[int]:
    """``"0-4"``, ``"0,2,7"``, ``"3"`` or a mix (``"0-2,9"``): the one seed syntax of every command,
    at most ``CAPS["seeds"]`` seeds (:func:`uamcts.agent.cli_args.parse_seeds`)."""
    from uamcts.agent.cli_args import parse_seeds as parse

    return parse(text, "--seeds")


def _names(text: str, flag: str) -> list[str]:
    names = [n.strip() for n in str(text).split(",") if n.strip()]
    if not names:
        raise ConfigError(f"{flag} must name at least one backend, got {text!r}")
    return names


def _options(text: str | None, flag: str, names: list[str], names_flag: str) -> dict:
    from uamcts.agent.cli_args import json_object

    value = json_object(text, flag, "{name: {option: value}}")
    other = next((k for k in value if k not in names), None)
    if other is not None:
        raise ConfigError(f"{flag} has options for {other!r}, which {names_flag} does not name "
                          f"({', '.join(names)})")
    bad = next((k for k, v in value.items() if not isinstance(v, dict)), None)
    if bad is not None:
        raise ConfigError(f"{flag} must be JSON {{name: {{option: value}}}}; the value of {bad!r} "
                          f"is not an object: {text}")
    from uamcts.models.options import check_options
    from uamcts.models.priors.base import prior_class
    from uamcts.models.scorers.base import scorer_class

    kind, backend_class = ("prior", prior_class) if flag == "--prior-options" else ("scorer", scorer_class)
    for name, options in value.items():  # misspelt options, before any backend is built
        try:
            cls = backend_class(name)
        except ImportError:  # an optional backend whose package is missing: reported as skipped
            continue
        check_options(kind, name, cls, options)
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.models.quality import DEFAULT_PRIORS, DEFAULT_SCORERS

    parser.add_argument("--priors", default=",".join(DEFAULT_PRIORS), metavar="A,B",
                        help="priors to evaluate (default: %(default)s; embedding is skipped with a "
                             "note if its package is missing; openai, hf, llamacpp only when named)")
    parser.add_argument("--scorers", default=",".join(DEFAULT_SCORERS), metavar="A,B",
                        help="progress scorers to evaluate (default: %(default)s)")
    from uamcts.agent.cli_args import CAPS

    parser.add_argument("--seeds", default="0-4",
                        help="initial-condition seeds per task, e.g. 0-4 or 0,2,7, at most "
                             f"{CAPS['seeds']} (default 0-4)")
    parser.add_argument("--layout", default="galley", help="kitchen layout (default galley)")
    parser.add_argument("--prior-options", default=None, metavar="JSON",
                        help='constructor options per prior, e.g. \'{"openai": {"base_url": "...", "model": "..."}}\'')
    parser.add_argument("--scorer-options", default=None, metavar="JSON",
                        help='constructor options per scorer, e.g. \'{"oracle": {"seed": 1}}\'')
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.errors import UnknownNameError
    from uamcts.models import PRIOR_NAMES, SCORER_NAMES
    from uamcts.models.quality import evaluate_models, summary_lines
    from uamcts.domain.initial import check_layout

    # every argument before the first backend loads
    priors, scorers = _names(args.priors, "--priors"), _names(args.scorers, "--scorers")
    for kind, names, valid in (("prior", priors, PRIOR_NAMES), ("scorer", scorers, SCORER_NAMES)):
        for name in names:
            if name not in valid:
                raise UnknownNameError(kind, name, valid)
    seeds = parse_seeds(args.seeds)
    check_layout(args.layout)
    prior_options = _options(args.prior_options, "--prior-options", priors, "--priors")
    scorer_options = _options(args.scorer_options, "--scorer-options", scorers, "--scorers")
    result = evaluate_models(priors, scorers, seeds, args.layout, prior_options=prior_options,
                             scorer_options=scorer_options, progress=not args.no_progress)
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        print("\n".join(summary_lines(result)))
    return 0
