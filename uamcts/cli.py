"""The `uamcts` command line.

Each sub-command lives in its own module under ``uamcts.commands`` and exposes two functions:
``add_arguments(parser)`` and ``run(args) -> int``. Deliberate errors (:class:`UamctsError`) become
one line on stderr and exit code 2; nothing else is caught.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys

from uamcts.errors import UamctsError
from uamcts.threads import NUMPY_BLAS_VARIABLES, THREAD_VARIABLES, default_to_one_thread

# name -> (module, one-line help). Order is the order of `uamcts --help`.
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("uamcts.commands.demo", "run T1 with the full method and write runs/demo/"),
    "tasks": ("uamcts.commands.tasks", "list the tasks with their optimal plan lengths"),
    "render": ("uamcts.commands.render", "render the initial scene of a task to a PNG"),
    "expert": ("uamcts.commands.expert", "execute the optimal symbolic plan in physics"),
    "ground": ("uamcts.commands.ground", "the goal an instruction is understood to ask for"),
    "plan": ("uamcts.commands.plan", "run one planning episode"),
    "eval": ("uamcts.commands.evaluate", "reproduce Table I over tasks, methods and seeds"),
    "report": ("uamcts.commands.report", "tables and plots of an eval directory as it stands"),
    "compare": ("uamcts.commands.compare", "two eval directories, episode by episode"),
    "trend": ("uamcts.commands.trend", "sweeps that differ in one setting, side by side"),
    "collect": ("uamcts.commands.collect", "collect world-model transitions in physics"),
    "train-wm": ("uamcts.commands.train_wm", "train the ensemble world model"),
    "train-scorer": ("uamcts.commands.train_scorer", "train the learned progress scorer"),
    "train-prior": ("uamcts.commands.train_prior", "train the learned action prior"),
    "eval-wm": ("uamcts.commands.eval_wm", "evaluate a world-model checkpoint"),
    "eval-models": ("uamcts.commands.eval_models", "quality report of scorers and priors"),
    "eval-grounders": ("uamcts.commands.eval_grounders", "how well each goal grounder reads instructions"),
    "eval-perception": ("uamcts.commands.eval_perception",
                        "how well the belief from the robot's cameras tracks the simulator"),
    "bench": ("uamcts.commands.bench", "measure speed (--json)"),
}


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on bad usage already; keep its one-line message."""


def _available() -> dict[str, tuple[str, str]]:
    # A command whose module is not written yet is simply not offered (the project grows command
    # by command); an import error inside an existing module is a real bug and propagates.
    out = {}
    for name, (module, help_text) in COMMANDS.items():
        if importlib.util.find_spec(module) is not None:
            out[name] = (module, help_text)
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uamcts", description=__doc__.splitlines()[0])
    from uamcts import __version__

    parser.add_argument("--version", action="version", version=f"uamcts {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in _available().items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


#: commands whose torch training sets its own thread count (--threads); for them only numpy's
#: BLAS is limited to one thread
TRAINING_COMMANDS = frozenset({"train-wm", "train-scorer", "train-prior"})


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose otherwise
    # before any command imports numpy: one BLAS thread per process (see uamcts.threads)
    words = sys.argv[1:] if argv is None else argv
    command = next((w for w in words if not w.startswith("-")), None)
    default_to_one_thread(NUMPY_BLAS_VARIABLES if command in TRAINING_COMMANDS else THREAD_VARIABLES)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        code = int(args._run(args) or 0)
        sys.stdout.flush()  # here, so that a closed pipe is the BrokenPipeError caught below
        return code
    except UamctsError as err:
        print(f"uamcts {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"uamcts {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # the reader went away (``uamcts report DIR | head``): what was written is all it
        # wanted. Point stdout at devnull so the interpreter's final flush does not raise again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
