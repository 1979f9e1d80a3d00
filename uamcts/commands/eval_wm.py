"""`uamcts eval-wm`: evaluate a world-model checkpoint on episodes it never trained on.

Unseen seeds, an unseen layout and the T1-T5 expert trajectories: one-step and open-loop exact
match, per-fact F1, p_success AUROC, u_WM error AUROC, and a calibration plot. See
docs/world_model.md for the definitions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


#: generated transitions per subset, and evaluation seeds of the all_actions subset
MAX_TRANSITIONS, MAX_ACTION_SEEDS = 1_000_000, 1_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from uamcts.agent.cli_args import SEED_HELP, int_arg, seed_arg

    parser.add_argument("--checkpoint", default=None, metavar="PATH",
                        help="checkpoint file or directory (default: the shipped one)")
    parser.add_argument("--data", default=None, metavar="DIR",
                        help="an eval-split dataset (uamcts collect --split eval); default: generate "
                             "the evaluation episodes now from the checkpoint's source")
    parser.add_argument("--source", default=None, choices=("symbolic", "physics"),
                        help="source of generated evaluation episodes (default: the checkpoint's)")
    parser.add_argument("--transitions", type=int_arg("--transitions", 1, MAX_TRANSITIONS), default=6000,
                        metavar="N", help=f"generated transitions per subset, 1-{MAX_TRANSITIONS} "
                                          "(default 6000)")
    parser.add_argument("--seed", type=seed_arg(), default=0,
                        help=f"seed of the generated episodes, {SEED_HELP} (default 0)")
    parser.add_argument("--all-action-seeds", type=int_arg("--all-action-seeds", 0, MAX_ACTION_SEEDS),
                        default=4, metavar="N",
                        help="the all_actions subset: every action at the states of the T1-T5 optimal "
                             f"plans (symbolic), N evaluation seeds per task and layout, 0-{MAX_ACTION_SEEDS} "
                             "(default 4; 0: skip)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where eval.json and calibration.png go: new, empty, or an earlier "
                             "evaluation's (default runs/eval-wm/<name>)")
    parser.add_argument("--backend", default="numpy", choices=("numpy", "torch"), help="inference path")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.agent.cli_args import check_output_dir, write_output_text
    from uamcts.models.world_model.checkpoint import load_checkpoint
    from uamcts.models.world_model.heldout import all_action_set, eval_sets, evaluate, summary_lines
    from uamcts.models.world_model.inference import NumpyEnsemble, TorchEnsemble

    ckpt = load_checkpoint(args.checkpoint)
    model = NumpyEnsemble(ckpt) if args.backend == "numpy" else TorchEnsemble(ckpt)
    source = args.source or (ckpt.source if ckpt.source in ("symbolic", "physics") else "symbolic")
    out = Path(args.out) if args.out is not None else Path("runs") / "eval-wm" / ckpt.path.parent.name
    check_output_dir(out, "--out", must_be_empty_or_resumable="eval.json")
    if args.data is not None:
        from uamcts.errors import DatasetError

        if not Path(args.data).is_dir():
            raise DatasetError(f"--data {args.data}: no such dataset directory")
    sets = eval_sets(source, args.transitions, args.seed, args.data)
    out.mkdir(parents=True, exist_ok=True)
    every = all_action_set(args.all_action_seeds, args.seed) if args.all_action_seeds > 0 else None
    result = evaluate(model, sets, plot=out / "calibration.png", all_actions=every)
    result = {"checkpoint": str(ckpt.path), "checkpoint_source": ckpt.source,
              "eval_source": source if args.data is None else f"dataset {args.data}", **result}
    if args.json:  # the result first: a failed write does not lose it
        print(json.dumps(result, indent=2))
    else:
        print(f"{ckpt.path} ({ckpt.source} source), evaluated on {result['eval_source']}:")
        print("\n".join(summary_lines(result)))
    write_output_text(out / "eval.json", json.dumps(result, indent=2) + "\n")
    if not args.json:
        print(f"written: {out / 'eval.json'}, {out / 'calibration.png'}")
    return 0
