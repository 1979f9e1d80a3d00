"""`uamcts collect`: collect world-model transitions (resumable, parallel, sharded).

The exploration policy (type-legal random actions mixed with expert segments of training tasks of
the task family, never T1-T5) runs across layouts and seeds in worker processes. Rerunning the
same command continues an interrupted collection. See docs/world_model.md.
"""

from __future__ import annotations

import argparse
import json


#: the most transitions one collection takes (the shipped datasets hold 10^4-10^5)
MAX_TRANSITIONS = 10_000_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import CAPS, SEED_HELP, float_arg, int_arg, seed_arg
    from uamcts.domain.vocabulary import NUM_ACTIONS

    parser.add_argument("--transitions", type=int_arg("--transitions", 1, MAX_TRANSITIONS),
                        required=True, metavar="N",
                        help=f"transitions to collect in total, 1-{MAX_TRANSITIONS} (the eval "
                             "split: a third per subset)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="dataset directory: new, empty, or a dataset to resume")
    parser.add_argument("--workers", type=int_arg("--workers", 1, CAPS["workers"]), default=1,
                        metavar="K", help=f"worker processes, 1-{CAPS['workers']} (default 1)")
    parser.add_argument("--source", default="physics", choices=("physics", "symbolic"),
                        help="physics (the MuJoCo kitchen, default) or symbolic (the symbolic domain "
                             "with synthesised features)")
    parser.add_argument("--split", default="train", choices=("train", "eval"),
                        help="train (training layouts) or eval (unseen seeds, the unseen layout, "
                             "T1-T5 expert trajectories)")
    parser.add_argument("--seed", type=seed_arg(), default=0, help=f"base seed, {SEED_HELP} (default 0)")
    parser.add_argument("--shard-size", type=int_arg("--shard-size", 1, MAX_TRANSITIONS), default=None,
                        metavar="N", help=f"transitions per shard, 1-{MAX_TRANSITIONS} (default 5000 "
                                          "symbolic, 500 physics)")
    parser.add_argument("--p-expert", type=float_arg("--p-expert", 0.0, 1.0), default=0.15, metavar="P",
                        help="per-step probability of starting an expert segment, 0-1 (default 0.15)")
    parser.add_argument("--p-applicable", type=float_arg("--p-applicable", 0.0, 1.0), default=0.5,
                        metavar="P",
                        help="share of random actions drawn among the applicable ones, 0-1 (default 0.5)")
    parser.add_argument("--probes", type=int_arg("--probes", 0, NUM_ACTIONS), default=0, metavar="K",
                        help="action probes: at every visited state also record K extra actions drawn "
                             "uniformly among all (applied to the same state, no move on; symbolic "
                             f"source only; 0-{NUM_ACTIONS}, the number of actions; default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the manifest as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_dir
    from uamcts.errors import ConfigError
    from uamcts.models.world_model.collect import PolicyConfig, collect
    from uamcts.models.world_model.dataset import MANIFEST

    if args.probes and args.source != "symbolic":
        raise ConfigError(f"--probes {args.probes} needs --source symbolic: in physics every probe "
                          "would be a whole primitive executed and rolled back")
    check_output_dir(args.out, "--out", must_be_empty_or_resumable=MANIFEST)
    shard = args.shard_size or (5000 if args.source == "symbolic" else 500)
    policy = PolicyConfig(p_expert=args.p_expert, p_applicable=args.p_applicable,
                          probes=args.probes)
    manifest = collect(args.out, args.transitions, workers=args.workers, source=args.source,
                       seed=args.seed, shard_size=shard, split=args.split, policy=policy,
                       progress=not args.no_progress)
    if args.json:
        print(json.dumps(manifest, indent=2))
    else:
        c = manifest["counts"]
        state = "complete" if manifest["complete"] else "incomplete"
        print(f"{args.out}: {c['transitions']} transitions in {len(manifest['shards'])} shards, "
              f"{c['episodes']} episodes, {c['successes']} successes ({manifest['source']} source, {state})")
    return 0
