"""`uamcts eval-grounders`: how well each goal grounder reads instructions.

Accuracy on T1-T5 and a suite (canonical texts and rewordings, against each task's true goal),
refusal of the refused corpus, accuracy by confidence, latency; see
:mod:`uamcts.models.grounders.evaluation`.
"""

from __future__ import annotations

import argparse
import json
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.models.grounders import DEFAULT_GROUNDER, GROUNDER_NAMES
    from uamcts.models.grounders.evaluation import SET_NAMES

    parser.add_argument("--grounders", default=DEFAULT_GROUNDER, metavar="G1,G2",
                        help=f"grounders to measure, comma separated: {', '.join(GROUNDER_NAMES)} "
                             f"(default: {DEFAULT_GROUNDER}, the agent's; reading every text takes "
                             "it minutes on 2 cores, --sample N fewer)")
    parser.add_argument("--suites", default="unseen", metavar="S1,S2",
                        help="suites whose tasks are read besides T1-T5 (shipped names or "
                             "FILE.json; default: unseen)")
    parser.add_argument("--grounder-options", default=None, metavar="JSON",
                        help="options of every grounder measured, e.g. '{\"threshold\": 0.5}'")
    parser.add_argument("--sample", type=_sample_size, default=None, metavar="N",
                        help="read a seeded sample of N rewordings and N refused texts of every set "
                             "(canonical instructions all), for slow grounders; default: every text")
    parser.add_argument("--sets", default=None, metavar="S1,S2",
                        help=f"rewording and refusal sets to read: {', '.join(SET_NAMES)} (default: "
                             "all; the canonical instructions are always read)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="write grounding.md and grounding.json here")
    parser.add_argument("--json", action="store_true", help="print the reports as JSON")


def _sample_size(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number from 1 to 10000, got {text!r}") from None
    if not 1 <= n <= 10000:
        raise argparse.ArgumentTypeError(f"must be a whole number from 1 to 10000, got {text!r}")
    return n


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_dir, json_object, write_output_text
    from uamcts.errors import ConfigError, UnknownNameError
    from uamcts.models.grounders import GROUNDER_NAMES, make_grounder
    from uamcts.models.grounders.evaluation import evaluate_grounder, render_markdown
    from uamcts.domain.suites import load_suite

    names = [n.strip() for n in args.grounders.split(",") if n.strip()]
    if not names:
        raise ConfigError(f"--grounders names no grounder: {args.grounders!r}")
    for n in names:
        if n not in GROUNDER_NAMES:
            raise UnknownNameError("grounder", n, GROUNDER_NAMES)
    names = list(dict.fromkeys(names))
    suites = [s.strip() for s in args.suites.split(",") if s.strip()]
    for s in suites:
        load_suite(s)  # a bad suite exits 2 before any grounder loads
    sets = None
    if args.sets is not None:
        from uamcts.models.grounders.evaluation import check_sets

        sets = [x.strip() for x in args.sets.split(",") if x.strip()]
        try:
            check_sets(sets or [args.sets])
        except ConfigError as e:
            raise ConfigError(f"--sets: {e}") from None
    options = json_object(args.grounder_options, "--grounder-options", "grounder options")
    out = check_output_dir(args.out, "--out", must_be_empty_or_resumable="grounding.json") \
        if args.out else None
    reports = []
    for n in names:
        with make_grounder(n, **options) as g:
            def progress(done, total, n=n):
                if not args.json and sys.stderr.isatty():
                    print(f"\r{n}: {done}/{total}", end="", file=sys.stderr, flush=True)

            reports.append(evaluate_grounder(g, suites, progress=progress, sample=args.sample,
                                            sets=sets))
    md = render_markdown(reports)
    if args.json:
        print(json.dumps(reports, indent=2))
    else:
        print(md, end="")
        for rep in reports:
            errs = rep["errors"]
            acc = rep["accepted_refusals"]
            if errs or acc:
                print(f"\n{rep['grounder']}: {len(errs)} misread, {len(acc)} accepted that should "
                      "be refused; first ones:")
                for e in errs[:5]:
                    print(f"  {e['task']}: {e['text'][:70]!r} -> {e['read']} (true {e['true']})")
                for e in acc[:3]:
                    print(f"  accepted: {e['text'][:70]!r} -> {e['read']}")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_output_text(out / "grounding.md", md)
        write_output_text(out / "grounding.json", json.dumps(reports, indent=2))
    return 0
