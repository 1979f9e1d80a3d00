"""`uamcts collect`: collect world-model transitions (resumable, parallel, sharded).

The exploration policy (type-legal random actions mixed with expert segments of training tasks of
the task family, never T1-T5) runs across layouts and seeds in worker processes. Rerunning the
same command continues an interrupted collection. See docs/world_model.md.
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--transitions", type=int, required=True, metavar="N",
                        help="transitions to collect in total (the eval split: a third per subset)")
    parser.add_argument("--out", required=True, metavar="DIR", help="dataset directory")
    parser.add_argument("--workers", type=int, default=1, metavar="K", help="worker processes (default 1)")
    parser.add_argument("--source", default="physics", choices=("physics", "symbolic"),
                        help="physics (the MuJoCo kitchen, default) or symbolic (the symbolic domain "
                             "with synthesised features)")
    parser.add_argument("--split", default="train", choices=("train", "eval"),
                        help="train (training layouts) or eval (unseen seeds, the unseen layout, "
                             "T1-T5 expert trajectories)")
    parser.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    parser.add_argument("--shard-size", type=int, default=None, metavar="N",
                        help="transitions per shard (default 5000 symbolic, 500 physics)")
    parser.add_argument("--p-expert", type=float, default=0.15,
                        help="per-step probability of starting an expert segment (default 0.15)")
    parser.add_argument("--p-applicable", type=float, default=0.5,
                        help="share of random actions drawn among the applicable ones (default 0.5)")
    parser.add_argument("--probes", type=int, default=0, metavar="K",
                        help="action probes: at every visited state also record K extra actions drawn "
                             "uniformly among all (applied to the same state, no move on; symbolic "
                             "source only; default 0)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the manifest as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.models.world_model.collect import PolicyConfig, collect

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
