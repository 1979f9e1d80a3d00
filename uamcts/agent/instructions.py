"""The instruction on the command line: which grounder reads it, what the referee judges, and
refusing what is not understood before any episode starts.

* ``--grounder NAME`` / ``--grounder-options JSON`` choose the goal grounder
  (:mod:`uamcts.models.grounders`);
* ``--instruction TEXT`` without ``--task`` plans for the goal the grounder reads; the episode is
  judged against that same goal (**self-judged**: nothing else knows what was meant) unless
  ``--goal "FACT,FACT,..."`` gives the true goal for the referee (facts as the vocabulary writes
  them, ``not FACT`` for a false one, ``tidy`` for every door closed and everything off);
* an instruction that is not understood (no goal, or a confidence below the grounder's
  threshold) is refused with exit code 2 and one line that says why and names the nearest goals
  it could mean; ``--force`` plans anyway.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from uamcts.errors import ConfigError

#: the id of a task made from the command line's instruction
INSTRUCTION_TASK_ID = "instruction"


def add_language_arguments(parser: argparse.ArgumentParser, *, goal: bool = True) -> None:
    from uamcts.models.grounders import DEFAULT_GROUNDER, GROUNDER_NAMES

    parser.add_argument("--grounder", default=DEFAULT_GROUNDER, metavar="NAME",
                        help=f"goal grounder that reads the instruction: {', '.join(GROUNDER_NAMES)} "
                             f"(default: {DEFAULT_GROUNDER})")
    parser.add_argument("--grounder-options", default=None, metavar="JSON",
                        help='keyword options of the grounder, e.g. \'{"threshold": 0.5}\'')
    parser.add_argument("--force", action="store_true",
                        help="plan even when the instruction is not understood (the goal read, if "
                             "any, is used; none: the episode ends at once as not_understood)")
    if goal:
        parser.add_argument("--goal", default=None, metavar="FACTS",
                            help="the true goal for the referee when planning an --instruction "
                                 "without --task: facts as the vocabulary writes them, comma "
                                 "separated, 'not FACT' for a false one, 'tidy' for every door "
                                 "closed and everything off (e.g. 'in(apple,fridge), tidy')")


def grounder_settings(args: argparse.Namespace) -> tuple[str, dict]:
    """(name, options) from the flags, checked: an unknown name or option exits 2."""
    from uamcts.agent.cli_args import json_object
    from uamcts.models.grounders import GROUNDER_NAMES, grounder_class
    from uamcts.models.options import check_options
    from uamcts.errors import UnknownNameError

    from uamcts.models.grounders import DEFAULT_GROUNDER

    name = getattr(args, "grounder", None) or DEFAULT_GROUNDER
    if name not in GROUNDER_NAMES:
        raise UnknownNameError("grounder", name, GROUNDER_NAMES)
    options = json_object(getattr(args, "grounder_options", None), "--grounder-options",
                          "grounder options")
    check_options("grounder", name, grounder_class(name), options)
    return name, options


def with_grounder(config, args: argparse.Namespace):
    """``config`` with the grounder the flags chose."""
    name, options = grounder_settings(args)
    return config.replace(grounder=name, grounder_options=options)


@dataclass(frozen=True)
class EpisodeTask:
    """The task an episode is judged on, the text the agent is told, and who judges."""

    task: object  # uamcts.domain.tasks.Task
    instruction: str | None  # None: the task's own text
    judged: str  # "task" | "self-judged" | "--goal"


def episode_task(args: argparse.Namespace, grounder) -> EpisodeTask:
    """What ``uamcts plan`` runs: ``--task`` (T1-T5 or ``<suite>/<id>``), or an
    ``--instruction`` alone (self-judged, or judged against ``--goal``)."""
    from uamcts.domain.goals import goal_task, parse_goal
    from uamcts.domain.tasks import get_task

    text = getattr(args, "instruction", None)
    if text is not None and not text.strip():
        raise ConfigError(f"--instruction must not be empty, got {text!r}")
    goal_text = getattr(args, "goal", None)
    if getattr(args, "task", None) is not None:
        if goal_text is not None:
            raise ConfigError("--goal gives the true goal of an --instruction planned without "
                              "--task; a --task has its own goal")
        return EpisodeTask(get_task(args.task), text, "task")
    if text is None:
        if goal_text is not None:
            raise ConfigError("--goal needs an --instruction: the agent is told words, never the goal")
        return EpisodeTask(get_task("T1"), None, "task")
    if goal_text is not None:
        goal = parse_goal(goal_text)
        return EpisodeTask(goal_task(goal, INSTRUCTION_TASK_ID, text.strip()), None, "--goal")
    grounding = grounder.ground(text)
    if grounding.goal is None:
        refuse(text, grounding)
    return EpisodeTask(goal_task(grounding.goal, INSTRUCTION_TASK_ID, text.strip()), None,
                       "self-judged")


def initial_observation(task, layout: str, seed: int):
    """The facts the episode starts from (what the robot sees before it acts)."""
    import numpy as np

    from uamcts.domain.initial import sample_initial

    return sample_initial(task, layout, np.random.default_rng(int(seed))).facts()


def refuse(instruction: str, grounding) -> None:
    from uamcts.models.grounders import NotUnderstoodError, nearest_goals

    raise NotUnderstoodError(instruction, grounding, nearest_goals(instruction))


def check_understood(grounder, instruction: str, facts, *, force: bool):
    """The grounding of ``instruction`` on the first observation; NotUnderstoodError (exit 2)
    unless it is understood or ``force``."""
    g = grounder.ground(instruction, facts)
    if not force and not g.understood(grounder.threshold):
        refuse(instruction, g)
    return g


__all__ = ["EpisodeTask", "INSTRUCTION_TASK_ID", "add_language_arguments", "check_understood",
           "episode_task", "grounder_settings", "initial_observation", "refuse", "with_grounder"]
