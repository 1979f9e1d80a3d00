"""`uamcts train-wm`: train the ensemble world model on a collected dataset.

Writes ``model.safetensors`` (with its JSON header), ``metrics.json``, ``config.json`` and
``loss_curves.png`` into the ``--out`` directory. See docs/world_model.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys


#: bounds of the network and training flags (far above the shipped model's: K=5, 128 units)
MAX_MEMBERS, MAX_HIDDEN, MAX_LAYERS, MAX_BATCH = 64, 4096, 8, 65_536
MAX_EPOCHS, MAX_LR, MAX_TIME_BUDGET_S, MAX_THREADS = 10_000, 10.0, 7 * 24 * 3600, 256


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import SEED_HELP, float_arg, int_arg, seed_arg

    parser.add_argument("--data", required=True, metavar="DIR", action="append",
                        help="dataset directory (uamcts collect); repeat it to train on several, e.g. "
                             "a symbolic and a physics one (see --physics-fraction)")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="checkpoint directory, e.g. models/checkpoints/NAME: new, empty, or "
                             "one holding a checkpoint (replaced)")
    parser.add_argument("--members", type=int_arg("--members", 1, MAX_MEMBERS), default=5,
                        help=f"ensemble size K, 1-{MAX_MEMBERS} (default 5)")
    parser.add_argument("--hidden", default="128,128",
                        help="hidden sizes of the discrete (facts, p_success) tower: 1 to "
                             f"{MAX_LAYERS} layers of 1-{MAX_HIDDEN} units (default 128,128)")
    parser.add_argument("--feature-hidden", default="64,64",
                        help="hidden sizes of the feature-delta tower, bounded as --hidden "
                             "(default 64,64)")
    parser.add_argument("--features-to-facts", action="store_true",
                        help="let the discrete tower read the features too")
    parser.add_argument("--heads", default="structured", choices=("structured", "bernoulli"),
                        help="structured (categorical fact groups, default) or bernoulli (every fact)")
    parser.add_argument("--no-residual", action="store_true", help="no residual (fact-flip) skip")
    parser.add_argument("--epochs", type=float_arg("--epochs", 0.0, MAX_EPOCHS, lo_open=True),
                        default=30.0, help=f"upper bound on epochs, > 0 and <= {MAX_EPOCHS} (default 30)")
    parser.add_argument("--batch-size", type=int_arg("--batch-size", 1, MAX_BATCH), default=256,
                        help=f"per-member batch size, 1-{MAX_BATCH} (default 256)")
    parser.add_argument("--lr", type=float_arg("--lr", 0.0, MAX_LR, lo_open=True), default=2e-3,
                        help=f"learning rate, > 0 and <= {MAX_LR:g} (default 2e-3)")
    parser.add_argument("--time-budget", type=float_arg("--time-budget", 0.0, MAX_TIME_BUDGET_S, lo_open=True),
                        default=840.0, metavar="S",
                        help="wall-time budget in seconds, > 0 and at most a week; the schedule is "
                             "fitted to it (default 840)")
    parser.add_argument("--budget-clock", default="wall", choices=("wall", "cpu"),
                        help="wall time, or process CPU time / threads (the time on dedicated cores; "
                             "fair on a shared machine); default wall")
    parser.add_argument("--threads", type=int_arg("--threads", 0, MAX_THREADS), default=0,
                        help=f"torch threads, 0-{MAX_THREADS} (default 0: torch's choice)")
    parser.add_argument("--probe-fraction", type=float_arg("--probe-fraction", 0.0, 1.0, hi_open=True),
                        default=None, metavar="F",
                        help="share of action-probe rows in each member's sample (default: as in the "
                             "data; 0 <= F < 1); the trajectory rows are bootstrapped in full")
    parser.add_argument("--physics-fraction", type=float_arg("--physics-fraction", 0.0, 1.0, hi_open=True),
                        default=None, metavar="F",
                        help="share of physics-source rows in each member's sample when physics and "
                             "symbolic datasets are given together (default: as in the data; "
                             "0 <= F < 1)")
    parser.add_argument("--seed", type=seed_arg(), default=0, help=f"seed, {SEED_HELP} (default 0)")
    parser.add_argument("--max-transitions", type=int_arg("--max-transitions", 0, 10**12), default=0,
                        metavar="N",
                        help="train on the first N transitions only (default: all)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_dir
    from uamcts.errors import ConfigError
    from uamcts.models.world_model.checkpoint import MODEL_FILE
    from uamcts.models.world_model.dataset import load_datasets
    from uamcts.models.world_model.network import WMConfig
    from uamcts.models.world_model.train import TrainConfig, train

    def sizes(text: str, flag: str) -> tuple[int, ...]:
        valid = f"1 to {MAX_LAYERS} comma-separated integers from 1 to {MAX_HIDDEN}"
        try:
            out = tuple(int(h) for h in str(text).split(",") if h.strip())
        except ValueError:
            raise ConfigError(f"{flag} must be {valid}, got {text!r}") from None
        if not 1 <= len(out) <= MAX_LAYERS or not all(1 <= h <= MAX_HIDDEN for h in out):
            raise ConfigError(f"{flag} must be {valid}, got {text!r}")
        return out

    cfg = WMConfig(members=args.members, hidden=sizes(args.hidden, "--hidden"),
                   feature_hidden=sizes(args.feature_hidden, "--feature-hidden"),
                   features_to_facts=args.features_to_facts, heads=args.heads,
                   residual=not args.no_residual, seed=args.seed)
    tc = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                     time_budget_s=args.time_budget, budget_clock=args.budget_clock, threads=args.threads,
                     seed=args.seed, probe_fraction=args.probe_fraction,
                     physics_fraction=args.physics_fraction)
    # a checkpoint directory: new, empty, or one holding a checkpoint (retraining replaces it)
    check_output_dir(args.out, "--out", must_be_empty_or_resumable=MODEL_FILE)
    data, manifests = load_datasets(args.data)
    sources = sorted({m.get("source", "unknown") for m in manifests})
    # a checkpoint trained on several sources says so: "physics+symbolic"
    source = "+".join(sources)
    if args.physics_fraction is not None and sources != ["physics", "symbolic"]:
        raise ConfigError(f"--physics-fraction mixes a physics and a symbolic dataset; the datasets "
                          f"given are {source}")
    if args.max_transitions:
        import numpy as np

        data = data.subset(np.arange(min(args.max_transitions, len(data))))
    command = " ".join(shlex.quote(a) for a in ["uamcts", *sys.argv[1:]])
    parts = [{"path": str(d), "source": m.get("source"), "counts": m.get("counts"),
              "commands": m.get("commands")} for d, m in zip(args.data, manifests)]
    meta = {**parts[0], "used_transitions": len(data)} if len(parts) == 1 else {
        "source": source, "datasets": parts, "used_transitions": len(data),
        "used_physics_transitions": int(data.physics.sum())}
    metrics = train(data, args.out, config=cfg, train_config=tc, source=source,
                    dataset_meta=meta, progress=not args.no_progress, command=command)
    metrics.pop("curves", None)
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        print(f"{metrics['checkpoint']}: {metrics['steps']} steps ({metrics['epochs']} epochs) in "
              f"{metrics['train_wall_time_s']} s; validation one-step exact match "
              f"{metrics['val_one_step_exact_match']:.4f}, p_success AUROC "
              f"{metrics['val_p_success_auroc'] if metrics['val_p_success_auroc'] is not None else 'n/a'}")
    return 0
