"""`uamcts train-prior`: train the learned action prior on the task family (never T1-T5).

The same data as `uamcts train-scorer` (symbolic A* expert plans of ``training_tasks`` and
replanned perturbed states), with the expert's next action as the label; writes the checkpoint
(default: the shipped models/checkpoints/prior_learned), ``metrics.json`` and ``config.json``.
"""

from __future__ import annotations

import argparse

from uamcts.commands.train_scorer import add_common_arguments, run_kind

KIND = "prior"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, KIND)


def run(args: argparse.Namespace) -> int:
    return run_kind(args, KIND)
