"""`uamcts train-scorer`: train the learned progress scorer on the task family (never T1-T5).

Builds symbolic expert trajectories (A*) and perturbed states of ``training_tasks``, trains a
small ensemble on checklist-progress labels and writes ``model.safetensors`` (JSON header),
``metrics.json`` and ``config.json`` into ``--out`` (default: the shipped
models/checkpoints/scorer_learned). ``--eval`` then reports the VOC on the T1-T5 expert
trajectories (test only: nothing of T1-T5 is trained on). See docs/models.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

KIND = "scorer"
#: the shipped checkpoints' DAgger rounds (docs/models.md: what each round changed)
DAGGER_ROUNDS = {"scorer": 3, "prior": 6}


def add_common_arguments(parser: argparse.ArgumentParser, kind: str) -> None:
    from uamcts.models.scorers.learned_net import CHECKPOINT_DIR

    members, epochs = (5, 30) if kind == "scorer" else (1, 30)
    parser.add_argument("--out", default=str(CHECKPOINT_DIR / f"{kind}_learned"), metavar="DIR",
                        help="checkpoint directory (default: the shipped %(default)s)")
    parser.add_argument("--tasks", type=int, default=192, help="training tasks of the family (default 192)")
    parser.add_argument("--task-seed", type=int, default=0, help="seed of training_tasks (default 0)")
    parser.add_argument("--seeds-per-task", type=int, default=2, help="initial states per task (default 2)")
    parser.add_argument("--walks", type=int, default=2, help="random walks per expert state (default 2)")
    parser.add_argument("--walk-len", type=int, default=4, help="longest random walk (default 4)")
    parser.add_argument("--replan-fraction", type=float, default=0.25,
                        help="share of perturbed states replanned for a next-action label (default 0.25)")
    parser.add_argument("--dagger-rounds", type=int, default=DAGGER_ROUNDS[kind], metavar="N",
                        help="DAgger rounds: roll out the prior on the training tasks, label the states it "
                             f"visits with A*, train again (default {DAGGER_ROUNDS[kind]})")
    parser.add_argument("--dagger-seeds", type=int, default=3, help="rollouts per task per round (default 3)")
    parser.add_argument("--dagger-temperature", type=float, default=2.0,
                        help="temperature of the rolled-out prior (default 2)")
    parser.add_argument("--dagger-explore", type=float, default=0.15,
                        help="chance of a random applicable action in a rollout (default 0.15)")
    if kind == "scorer":
        parser.add_argument("--progress-label", default="blend", choices=("blend", "checklist"),
                            help="training target: the checklist blended with the remaining optimal plan "
                                 "length (default), or the checklist alone (docs/models.md)")
        parser.add_argument("--dagger-prior", default=None, metavar="PATH",
                            help="the prior whose rollouts add states (default: the shipped prior)")
    parser.add_argument("--members", type=int, default=members, help=f"ensemble size (default {members})")
    parser.add_argument("--hidden", type=int, default=64, help="hidden width (default 64)")
    parser.add_argument("--raw-facts", action="store_true", help="also read the whole fact vector")
    parser.add_argument("--epochs", type=int, default=epochs, help=f"epochs (default {epochs})")
    parser.add_argument("--batch-size", type=int, default=256, help="batch size (default 256)")
    parser.add_argument("--lr", type=float, default=3e-3, help="peak learning rate (default 3e-3)")
    parser.add_argument("--time-budget", type=float, default=240.0, metavar="S",
                        help="stop after the epoch that passes this many seconds (default 240)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the data and training (default 0)")
    parser.add_argument("--eval", action="store_true", help="evaluate on the T1-T5 expert trajectories (seeds 0-4)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, KIND)


def run_kind(args: argparse.Namespace, kind: str) -> int:
    from uamcts.errors import ConfigError
    from uamcts.models.scorers.learned_data import add_policy_states, build_dataset
    from uamcts.models.scorers.learned_net import LearnedConfig, TrainSettings, save_checkpoint, train_model

    if args.tasks < 1 or args.members < 1 or args.hidden < 1 or args.epochs < 1:
        raise ConfigError("--tasks, --members, --hidden and --epochs must be positive")
    if args.dagger_rounds < 0 or args.dagger_seeds < 1 or args.dagger_temperature <= 0 \
            or not 0.0 <= args.dagger_explore <= 1.0:
        raise ConfigError("--dagger-rounds must be >= 0, --dagger-seeds >= 1, --dagger-temperature > 0 "
                          "and --dagger-explore in [0, 1]")
    progress = not args.no_progress
    data = build_dataset(args.tasks, task_seed=args.task_seed, seeds_per_task=args.seeds_per_task,
                         walks_per_state=args.walks, walk_len=args.walk_len,
                         replan_fraction=args.replan_fraction if kind == "prior" else 0.0,
                         seed=args.seed, progress=progress,
                         label=getattr(args, "progress_label", "checklist"))
    cfg = LearnedConfig(kind=kind, members=args.members, hidden=args.hidden, raw_facts=args.raw_facts)
    ts = TrainSettings(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed,
                       threads=args.threads, time_budget_s=args.time_budget)
    rollout = dict(seeds_per_task=args.dagger_seeds, temperature=args.dagger_temperature,
                   explore=args.dagger_explore, progress=progress)
    if kind == "scorer" and args.dagger_rounds:
        from uamcts.models.scorers.learned_net import load_checkpoint

        prior = load_checkpoint(args.dagger_prior, kind="prior")
        for r in range(args.dagger_rounds):
            data = add_policy_states(data, prior, seed=args.seed + r + 1, **rollout)
    rounds = args.dagger_rounds if kind == "prior" else 0
    history = []
    for r in range(rounds + 1):
        ckpt, metrics = train_model(data, cfg, ts, progress=progress)
        history.append({"round": r, "examples": metrics["examples"], "val_top1": metrics.get("val_top1")})
        if r < rounds:
            data = add_policy_states(data, ckpt, seed=args.seed + r + 1, **rollout)
    metrics["dagger"] = history
    command = " ".join(shlex.quote(a) for a in ["uamcts", *sys.argv[1:]])
    ckpt.meta["training"]["command"] = command
    path = save_checkpoint(args.out, ckpt)
    metrics.update({"checkpoint": str(path), "dataset": data.meta, "command": command,
                    "size_bytes": path.stat().st_size})
    if args.eval:
        from uamcts.models.evaluate import evaluate_prior, evaluate_scorer, expert_trajectories

        trajectories = expert_trajectories(range(5))
        if kind == "scorer":
            from uamcts.models.scorers.learned import LearnedScorer

            r = evaluate_scorer(LearnedScorer(checkpoint=path), trajectories)
        else:
            from uamcts.models.priors.learned import LearnedPrior

            r = evaluate_prior(LearnedPrior(checkpoint=path), trajectories)
        r.pop("info", None)
        metrics["t1_t5"] = r
    out = Path(path).parent
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    (out / "config.json").write_text(json.dumps({"config": cfg.to_dict(), "settings": ts.__dict__,
                                                 "dataset": data.meta}, indent=2) + "\n")
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        line = (f"{path}: {metrics['examples']} examples, {metrics['epochs']} epochs in {metrics['train_s']} s; "
                f"loss {metrics['initial_train_loss']:.4f} -> {metrics['train_loss']:.4f}, "
                f"validation (held-out training triples) ")
        line += (f"MAE {metrics['val_mae']:.4f}" if kind == "scorer" else f"top-1 {metrics['val_top1']:.3f}") \
            if ("val_mae" in metrics or "val_top1" in metrics) else "n/a"
        print(line)
        if "t1_t5" in metrics:
            r = metrics["t1_t5"]
            print(f"T1-T5: VOC {r['voc']:.3f}, MAE {r['mae']:.3f}" if kind == "scorer"
                  else f"T1-T5: expert mass {r['expert_mass']:.3f}, top-1 {r['top1']:.3f}")
    return 0


def run(args: argparse.Namespace) -> int:
    return run_kind(args, KIND)
