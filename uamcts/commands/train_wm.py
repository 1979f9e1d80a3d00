"""`uamcts train-wm`: train the ensemble world model on a collected dataset.

Writes ``model.safetensors`` (with its JSON header), ``metrics.json``, ``config.json`` and
``loss_curves.png`` into the ``--out`` directory. See docs/world_model.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", required=True, metavar="DIR", action="append",
                        help="dataset directory (uamcts collect); repeat it to train on several, e.g. "
                             "a symbolic and a physics one (see --physics-fraction)")
    parser.add_argument("--out", required=True, metavar="DIR", help="checkpoint directory, e.g. models/checkpoints/NAME")
    parser.add_argument("--members", type=int, default=5, help="ensemble size K (default 5)")
    parser.add_argument("--hidden", default="128,128",
                        help="hidden sizes of the discrete (facts, p_success) tower (default 128,128)")
    parser.add_argument("--feature-hidden", default="64,64",
                        help="hidden sizes of the feature-delta tower (default 64,64)")
    parser.add_argument("--features-to-facts", action="store_true",
                        help="let the discrete tower read the features too")
    parser.add_argument("--heads", default="structured", choices=("structured", "bernoulli"),
                        help="structured (categorical fact groups, default) or bernoulli (every fact)")
    parser.add_argument("--no-residual", action="store_true", help="no residual (fact-flip) skip")
    parser.add_argument("--epochs", type=float, default=30.0, help="upper bound on epochs (default 30)")
    parser.add_argument("--batch-size", type=int, default=256, help="per-member batch size (default 256)")
    parser.add_argument("--lr", type=float, default=2e-3, help="learning rate (default 2e-3)")
    parser.add_argument("--time-budget", type=float, default=840.0, metavar="S",
                        help="wall-time budget in seconds; the schedule is fitted to it (default 840)")
    parser.add_argument("--budget-clock", default="wall", choices=("wall", "cpu"),
                        help="wall time, or process CPU time / threads (the time on dedicated cores; "
                             "fair on a shared machine); default wall")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (default: torch's choice)")
    parser.add_argument("--probe-fraction", type=float, default=None, metavar="F",
                        help="share of action-probe rows in each member's sample (default: as in the "
                             "data); the trajectory rows are bootstrapped in full")
    parser.add_argument("--physics-fraction", type=float, default=None, metavar="F",
                        help="share of physics-source rows in each member's sample when physics and "
                             "symbolic datasets are given together (default: as in the data)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    parser.add_argument("--max-transitions", type=int, default=0, metavar="N",
                        help="train on the first N transitions only (default: all)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.errors import ConfigError
    from uamcts.models.world_model.dataset import load_datasets
    from uamcts.models.world_model.network import WMConfig
    from uamcts.models.world_model.train import TrainConfig, train

    def sizes(text: str, flag: str) -> tuple[int, ...]:
        try:
            return tuple(int(h) for h in str(text).split(",") if h.strip())
        except ValueError:
            raise ConfigError(f"{flag} must be comma-separated integers, got {text!r}") from None

    cfg = WMConfig(members=args.members, hidden=sizes(args.hidden, "--hidden"),
                   feature_hidden=sizes(args.feature_hidden, "--feature-hidden"),
                   features_to_facts=args.features_to_facts, heads=args.heads,
                   residual=not args.no_residual, seed=args.seed)
    tc = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr,
                     time_budget_s=args.time_budget, budget_clock=args.budget_clock, threads=args.threads,
                     seed=args.seed, probe_fraction=args.probe_fraction,
                     physics_fraction=args.physics_fraction)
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
