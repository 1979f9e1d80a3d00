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


#: bounds of the data, network and training flags (far above the shipped checkpoints' values)
MAX_TASKS, MAX_PER_TASK, MAX_WALK, MAX_ROUNDS = 100_000, 1_000, 100, 100
MAX_MEMBERS, MAX_HIDDEN, MAX_EPOCHS, MAX_BATCH = 64, 4096, 10_000, 65_536
MAX_LR, MAX_TIME_BUDGET_S, MAX_THREADS, MAX_TEMPERATURE = 10.0, 7 * 24 * 3600, 256, 1000.0


def add_common_arguments(parser: argparse.ArgumentParser, kind: str) -> None:
    from uamcts.agent.cli_args import SEED_HELP, float_arg, int_arg, seed_arg
    from uamcts.models.learned.network import CHECKPOINT_DIR

    members, epochs = (5, 30) if kind == "scorer" else (1, 30)
    parser.add_argument("--out", default=str(CHECKPOINT_DIR / f"{kind}_learned"), metavar="DIR",
                        help="checkpoint directory (new, empty, or holding a checkpoint, which is "
                             "replaced) or FILE.safetensors (default: the shipped %(default)s)")
    parser.add_argument("--tasks", type=int_arg("--tasks", 1, MAX_TASKS), default=192,
                        help=f"training tasks of the family, 1-{MAX_TASKS} (default 192)")
    parser.add_argument("--task-seed", type=seed_arg("--task-seed"), default=0,
                        help=f"seed of training_tasks, {SEED_HELP} (default 0)")
    parser.add_argument("--seeds-per-task", type=int_arg("--seeds-per-task", 1, MAX_PER_TASK), default=2,
                        help=f"initial states per task, 1-{MAX_PER_TASK} (default 2)")
    parser.add_argument("--walks", type=int_arg("--walks", 0, MAX_WALK), default=2,
                        help=f"random walks per expert state, 0-{MAX_WALK} (default 2)")
    parser.add_argument("--walk-len", type=int_arg("--walk-len", 0, MAX_WALK), default=4,
                        help=f"longest random walk, 0-{MAX_WALK} (default 4)")
    parser.add_argument("--replan-fraction", type=float_arg("--replan-fraction", 0.0, 1.0), default=0.25,
                        help="share of perturbed states replanned for a next-action label, 0-1 (default 0.25)")
    parser.add_argument("--dagger-rounds", type=int_arg("--dagger-rounds", 0, MAX_ROUNDS),
                        default=DAGGER_ROUNDS[kind], metavar="N",
                        help="DAgger rounds: roll out the prior on the training tasks, label the states it "
                             f"visits with A*, train again, 0-{MAX_ROUNDS} (default {DAGGER_ROUNDS[kind]})")
    parser.add_argument("--dagger-seeds", type=int_arg("--dagger-seeds", 1, MAX_PER_TASK), default=3,
                        help=f"rollouts per task per round, 1-{MAX_PER_TASK} (default 3)")
    parser.add_argument("--dagger-temperature",
                        type=float_arg("--dagger-temperature", 0.0, MAX_TEMPERATURE, lo_open=True),
                        default=2.0, help=f"temperature of the rolled-out prior, > 0 and <= "
                                          f"{MAX_TEMPERATURE:g} (default 2)")
    parser.add_argument("--dagger-explore", type=float_arg("--dagger-explore", 0.0, 1.0), default=0.15,
                        help="chance of a random applicable action in a rollout, 0-1 (default 0.15)")
    if kind == "scorer":
        parser.add_argument("--progress-label", default="blend", choices=("blend", "checklist"),
                            help="training target: the checklist blended with the remaining optimal plan "
                                 "length (default), or the checklist alone (docs/models.md)")
        parser.add_argument("--dagger-prior", default=None, metavar="PATH",
                            help="the prior whose rollouts add states (default: the shipped prior)")
    parser.add_argument("--members", type=int_arg("--members", 1, MAX_MEMBERS), default=members,
                        help=f"ensemble size, 1-{MAX_MEMBERS} (default {members})")
    parser.add_argument("--hidden", type=int_arg("--hidden", 1, MAX_HIDDEN), default=64,
                        help=f"hidden width, 1-{MAX_HIDDEN} (default 64)")
    parser.add_argument("--raw-facts", action="store_true", help="also read the whole fact vector")
    parser.add_argument("--epochs", type=int_arg("--epochs", 1, MAX_EPOCHS), default=epochs,
                        help=f"epochs, 1-{MAX_EPOCHS} (default {epochs})")
    parser.add_argument("--batch-size", type=int_arg("--batch-size", 1, MAX_BATCH), default=256,
                        help=f"batch size, 1-{MAX_BATCH} (default 256)")
    parser.add_argument("--lr", type=float_arg("--lr", 0.0, MAX_LR, lo_open=True), default=3e-3,
                        help=f"peak learning rate, > 0 and <= {MAX_LR:g} (default 3e-3)")
    parser.add_argument("--time-budget", type=float_arg("--time-budget", 0.0, MAX_TIME_BUDGET_S, lo_open=True),
                        default=240.0, metavar="S",
                        help="stop after the epoch that passes this many seconds, > 0 and at most a "
                             "week (default 240)")
    parser.add_argument("--threads", type=int_arg("--threads", 1, MAX_THREADS), default=1,
                        help=f"torch threads, 1-{MAX_THREADS} (default 1)")
    parser.add_argument("--seed", type=seed_arg(), default=0,
                        help=f"seed of the data and training, {SEED_HELP} (default 0)")
    parser.add_argument("--eval", action="store_true", help="evaluate on the T1-T5 expert trajectories (seeds 0-4)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, KIND)


def run_kind(args: argparse.Namespace, kind: str) -> int:
    from uamcts.agent.cli_args import write_output_text
    from uamcts.errors import ConfigError
    from uamcts.models.learned.data import add_policy_states, build_dataset
    from uamcts.models.learned.network import LearnedConfig, TrainSettings, save_checkpoint, train_model

    if args.tasks < 1 or args.members < 1 or args.hidden < 1 or args.epochs < 1:
        raise ConfigError("--tasks, --members, --hidden and --epochs must be positive")
    if args.dagger_rounds < 0 or args.dagger_seeds < 1 or args.dagger_temperature <= 0 \
            or not 0.0 <= args.dagger_explore <= 1.0:
        raise ConfigError("--dagger-rounds must be >= 0, --dagger-seeds >= 1, --dagger-temperature > 0 "
                          "and --dagger-explore in [0, 1]")
    check_output(args.out)
    if kind == "scorer" and args.dagger_rounds:  # the prior of the rollouts, before the data
        from uamcts.models.learned.network import load_checkpoint

        prior = load_checkpoint(args.dagger_prior, kind="prior")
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
        from uamcts.models.quality import evaluate_prior, evaluate_scorer, expert_trajectories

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
    try:
        write_output_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        write_output_text(out / "config.json", json.dumps({"config": cfg.to_dict(), "settings": ts.__dict__,
                                                           "dataset": data.meta}, indent=2) + "\n")
    except ConfigError:  # the checkpoint is written: its metrics are printed, then the error
        print(json.dumps(metrics, indent=2, default=str))
        raise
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


def check_output(out: str) -> None:
    """``--out``: a ``.safetensors`` file, or a checkpoint directory (new, empty or holding one)."""
    from uamcts.agent.cli_args import check_output_dir, check_output_file
    from uamcts.models.safetensors_io import MODEL_FILE

    if str(out).endswith(".safetensors"):
        check_output_file(out, "--out")
    else:
        check_output_dir(out, "--out", must_be_empty_or_resumable=MODEL_FILE)


def run(args: argparse.Namespace) -> int:
    return run_kind(args, KIND)
