"""`uamcts eval-wm`: evaluate a world-model checkpoint on episodes it never trained on.

Unseen seeds, an unseen layout and the T1-T5 expert trajectories: one-step and open-loop exact
match, per-fact F1, p_success AUROC, u_WM error AUROC, and a calibration plot. See
docs/world_model.md for the definitions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", default=None, metavar="PATH",
                        help="checkpoint file or directory (default: the shipped one)")
    parser.add_argument("--data", default=None, metavar="DIR",
                        help="an eval-split dataset (uamcts collect --split eval); default: generate "
                             "the evaluation episodes now from the checkpoint's source")
    parser.add_argument("--source", default=None, choices=("symbolic", "physics"),
                        help="source of generated evaluation episodes (default: the checkpoint's)")
    parser.add_argument("--transitions", type=int, default=6000, metavar="N",
                        help="generated transitions per subset (default 6000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated episodes (default 0)")
    parser.add_argument("--all-action-seeds", type=int, default=4, metavar="N",
                        help="the all_actions subset: every action at the states of the T1-T5 optimal "
                             "plans (symbolic), N evaluation seeds per task and layout (default 4; 0: skip)")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="where eval.json and calibration.png go (default runs/eval-wm/<name>)")
    parser.add_argument("--backend", default="numpy", choices=("numpy", "torch"), help="inference path")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")


def run(args: argparse.Namespace) -> int:
    from uamcts.models.world_model.checkpoint import load_checkpoint
    from uamcts.models.world_model.evaluate import all_action_set, eval_sets, evaluate, summary_lines
    from uamcts.models.world_model.inference import NumpyEnsemble, TorchEnsemble

    ckpt = load_checkpoint(args.checkpoint)
    model = NumpyEnsemble(ckpt) if args.backend == "numpy" else TorchEnsemble(ckpt)
    source = args.source or (ckpt.source if ckpt.source in ("symbolic", "physics") else "symbolic")
    sets = eval_sets(source, args.transitions, args.seed, args.data)
    out = Path(args.out) if args.out else Path("runs") / "eval-wm" / ckpt.path.parent.name
    out.mkdir(parents=True, exist_ok=True)
    every = all_action_set(args.all_action_seeds, args.seed) if args.all_action_seeds > 0 else None
    result = evaluate(model, sets, plot=out / "calibration.png", all_actions=every)
    result = {"checkpoint": str(ckpt.path), "checkpoint_source": ckpt.source,
              "eval_source": source if args.data is None else f"dataset {args.data}", **result}
    (out / "eval.json").write_text(json.dumps(result, indent=2) + "\n")
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{ckpt.path} ({ckpt.source} source), evaluated on {result['eval_source']}:")
        print("\n".join(summary_lines(result)))
        print(f"written: {out / 'eval.json'}, {out / 'calibration.png'}")
    return 0
