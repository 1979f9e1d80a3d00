"""`uamcts tasks`: list T1-T5 (or a suite's tasks) with their instructions and optimal plan lengths.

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
    parser.add_argument("--suite", default=None, metavar="NAME|FILE.json",
                        help="list a suite's tasks instead (shipped: unseen), with their goals and "
                             "rewordings")
    parser.add_argument("--plan", action="store_true", help="also print each optimal plan")
    parser.add_argument("--json", action="store_true", help="print a JSON list of objects")


def rows(layout: str = "galley", task_ids=None, with_plan: bool = False,
         suite: str | None = None) -> list[dict]:
    from uamcts.domain.goals import format_goal
    from uamcts.domain.initial import check_layout, sample_initial
    from uamcts.domain.astar import search
    from uamcts.domain.suites import load_suite
    from uamcts.domain.tasks import TASKS, get_task

    check_layout(layout)
    rewordings: dict[str, tuple[str, ...]] = {}
    if suite is not None:
        entries = load_suite(suite)
        rewordings = {st.id: st.rewordings for st in entries}
        tasks = [st.task for st in entries]
        if task_ids:
            tasks = [get_task(t if "/" in t else f"{suite}/{t}") for t in task_ids]
    else:
        tasks = [get_task(t) for t in task_ids] if task_ids else list(TASKS)
    out = []
    for task in tasks:
        ic = sample_initial(task, layout, np.random.default_rng(0))
        result = search(ic.facts(), task.goal)
        row = {"id": task.id, "instruction": task.instruction, "optimal_length": result.length}
        if suite is not None:
            row["goal"] = format_goal(task.goal)
            row["rewordings"] = list(rewordings.get(task.id, ()))
        if with_plan:
            row["plan"] = result.names
        out.append(row)
    return out


def run(args: argparse.Namespace) -> int:
    table = rows(args.layout, args.task, args.plan, args.suite)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    width = max(len(r["id"]) for r in table)
    for r in table:
        print(f"{r['id']:<{width}}  {r['optimal_length']:>3}  {r['instruction']}")
        if "goal" in r:
            print(" " * (width + 7) + f"goal: {r['goal']}")
        if args.plan:
            print(" " * (width + 7) + " ".join(r["plan"]))
    return 0
