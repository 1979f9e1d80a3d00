"""`uamcts tasks`: list T1-T5 with their instructions and optimal plan lengths.

The optimal length is that of the A* plan from ``sample_initial(task, layout,
np.random.default_rng(0))`` in the symbolic domain.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--layout", default="galley", help="kitchen layout (default: galley)")
    parser.add_argument("--task", action="append", default=None, metavar="ID",
                        help="only this task (repeatable; default: T1-T5)")
    parser.add_argument("--plan", action="store_true", help="also print each optimal plan")
    parser.add_argument("--json", action="store_true", help="print a JSON list of objects")


def rows(layout: str = "galley", task_ids=None, with_plan: bool = False) -> list[dict]:
    from uamcts.scenes.initial import check_layout, sample_initial
    from uamcts.scenes.search import search
    from uamcts.scenes.tasks import TASKS, get_task

    check_layout(layout)
    tasks = [get_task(t) for t in task_ids] if task_ids else list(TASKS)
    out = []
    for task in tasks:
        ic = sample_initial(task, layout, np.random.default_rng(0))
        result = search(ic.facts(), task.goal)
        row = {"id": task.id, "instruction": task.instruction, "optimal_length": result.length}
        if with_plan:
            row["plan"] = result.names
        out.append(row)
    return out


def run(args: argparse.Namespace) -> int:
    table = rows(args.layout, args.task, args.plan)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    width = max(len(r["id"]) for r in table)
    for r in table:
        print(f"{r['id']:<{width}}  {r['optimal_length']:>3}  {r['instruction']}")
        if args.plan:
            print(" " * (width + 7) + " ".join(r["plan"]))
    return 0
