"""Arguments shared by the `uamcts` commands: the agent's (`plan`, `eval`, `demo`) and the
AgentConfig they build, the bounds of numeric flags, JSON options, seed ranges, and the checks of
output paths that every command makes before it starts any work.

Output paths (for every command that writes):

- :func:`check_output_file` (``--out FILE.png``, ``--video FILE.mp4``, ...) and
  :func:`check_output_dir` (``--out DIR``) check a path before any work starts and raise one
  :class:`ConfigError` naming the flag, the path and why (a directory where a file is needed or the
  other way round, a parent that is a file, a directory where no file can be created). They
  create nothing: missing parent directories are created when the output is written, so the
  check looks at the nearest existing ancestor and creates and removes a probe file there.
- :func:`write_output_text` and :func:`output_file` write through a temporary file beside the
  target (``.NAME.tmpPID``), removed again when writing fails; an :class:`OSError` becomes a
  one-line :class:`ConfigError` (:func:`output_error`).

Bounds (:data:`CAPS`): each numeric flag has a range, shown in its ``--help``; :func:`int_arg`
and :func:`float_arg` make argparse types that refuse anything outside it (and NaN or infinity)
with a message naming the flag, the value and the range.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from uamcts.agent.config import GRASP_MODES, PERCEPTIONS, AgentConfig
from uamcts.errors import ConfigError
from uamcts.sim.robots import note_unvalidated_robot, robot_help
from uamcts.planner.config import PROFILES

_DEFAULT = AgentConfig.__dataclass_fields__

# -- bounds ------------------------------------------------------------------------------------
#: the largest seed any command takes (numpy, MuJoCo and the workers all take 32-bit seeds)
MAX_SEED = 2**31 - 1
#: the upper bounds of the numeric flags. Each is far above any useful value and keeps a typing
#: slip (one zero too many) from filling the memory; none can be overridden on the command line
#: (change the constant where a study needs more).
CAPS: dict[str, int] = {
    "seed": MAX_SEED,
    "seeds": 100_000,        # seeds in one --seeds range list
    "simulations": 20_000,   # per decision; 64 is the default, 1,000,000 took 10 GB in 90 s
    "max_steps": 1_000,      # primitives per episode; the default is 2 x optimal + 10 (40-60)
    "episodes": 10_000,      # per task and method
    "workers": 64,           # worker processes
    "size": 2_048,           # rendered image width in pixels
    "limit": 100,            # --retry-limit, --revisit-limit
    "video_every": 100_000,  # physics steps between video frames
}


def _bad(flag: str, text: str, valid: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(f"{flag} must be {valid}, got {text!r}")


def int_arg(flag: str, lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[lo, hi]``, else one message naming the value."""
    valid = f"an integer from {lo} to {hi}"

    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise _bad(flag, text, valid) from None
        if not lo <= value <= hi:
            raise _bad(flag, text, valid)
        return value

    parse.__name__ = "integer"
    return parse


def float_arg(flag: str, lo: float | None = None, hi: float | None = None, *,
              lo_open: bool = False, hi_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite float in the range (NaN and infinity are refused)."""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    valid = "a finite number" + (" " + " and ".join(parts) if parts else "")

    def parse(text: str) -> float:
        try:
            value = float(str(text).strip())
        except ValueError:
            raise _bad(flag, text, valid) from None
        if not math.isfinite(value):
            raise _bad(flag, text, valid)
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise _bad(flag, text, valid)
        if hi is not None and (value >= hi if hi_open else value > hi):
            raise _bad(flag, text, valid)
        return value

    parse.__name__ = "number"
    return parse


def seed_arg(flag: str = "--seed") -> Callable[[str], int]:
    """An argparse ``type`` for one seed: 0 to :data:`MAX_SEED`."""
    return int_arg(flag, 0, MAX_SEED)


SEED_HELP = f"0-{MAX_SEED}"


def timestep_arg(text: str) -> float:
    """An argparse ``type`` for ``--timestep``: a finite step in the kitchen's range."""
    value = float_arg("--timestep", lo=0.0, lo_open=True)(text)
    from uamcts.sim.kitchen import MAX_TIMESTEP, MIN_TIMESTEP

    if not MIN_TIMESTEP <= value <= MAX_TIMESTEP:
        raise _bad("--timestep", text, f"a physics step from {MIN_TIMESTEP} to {MAX_TIMESTEP} s")
    return value


timestep_arg.__name__ = "seconds"


def seed_count(text: str, flag: str = "--seeds", max_count: int = CAPS["seeds"]) -> int:
    """How many seeds the range list ``text`` (``0-9``, ``0,2,5-7``) names, counted without making
    the list; a ConfigError when that is more than ``max_count`` or a seed is above
    :data:`MAX_SEED`. Malformed text is left to the parser (:func:`parse_seeds`), which names it."""
    count = 0
    for part in str(text).split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            continue
        if max(a, b) > MAX_SEED:
            raise ConfigError(f"{flag} {text!r}: seeds go up to {MAX_SEED}")
        count += max(0, b - a + 1)
    if count > max_count:
        raise ConfigError(f"{flag} {text!r} names {count} seeds; at most {max_count} are taken")
    return count


def parse_seeds(text: str, flag: str = "--seeds", max_count: int = CAPS["seeds"]) -> list[int]:
    """``"0-4"``, ``"0,2,7"``, ``"3"`` or a mix (``"0-2,9"``) -> the sorted distinct seeds, with
    the bounds of :func:`seed_count` checked first (``0-99999999`` is refused at once, not after
    filling the memory). The syntax is :func:`uamcts.agent.evaluation.parse_seeds`'s."""
    from uamcts.agent.evaluation import parse_seeds as parse

    seed_count(text, flag, max_count)
    return parse(text)


# -- JSON options --------------------------------------------------------------------------------
class _NotFinite(ValueError):
    pass


def _refuse_constant(name: str):
    raise _NotFinite(f"{name} is not a number JSON allows")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise _NotFinite(f"{text} is out of the range of a float")
    return value


def _shown(text: str, limit: int = 80) -> str:
    return repr(text if len(text) <= limit else text[:limit] + "...")


def json_object(text: str | None, flag: str, what: str) -> dict:
    """A command-line JSON object (``{}`` when the flag is absent), or one clear ConfigError.
    Strict JSON: ``NaN``, ``Infinity`` and numbers too large for a float are refused."""
    if text is None:
        return {}
    if not str(text).strip():
        raise ConfigError(f"{flag} must be a JSON object of {what}, got {text!r}")
    try:
        value = json.loads(text, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{flag} must be a JSON object: {err.msg} at character {err.pos} "
                          f"of {_shown(text)}") from None
    except _NotFinite as err:
        raise ConfigError(f"{flag} must be a JSON object of finite numbers: {err} "
                          f"(in {_shown(text)})") from None
    except (ValueError, RecursionError) as err:  # an integer of 5,000 digits, [[[[...]]]]
        raise ConfigError(f"{flag} must be a JSON object: {_shown(text)} cannot be read "
                          f"({type(err).__name__})") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{flag} must be a JSON object of {what}, got a JSON "
                          f"{_json_type(value)}: {_shown(text)}")
    return value


def _json_type(value) -> str:
    return {list: "list", str: "string", bool: "boolean", int: "number", float: "number",
            type(None): "null"}.get(type(value), type(value).__name__)


# -- output paths -------------------------------------------------------------------------------
def _named(path, flag: str, what: str) -> str:
    text = os.fspath(path) if isinstance(path, os.PathLike) else path
    if not isinstance(text, str) or not text.strip():
        raise ConfigError(f"{flag} must name {what}, got {text!r}")
    if "\0" in text:
        raise ConfigError(f"{flag} {text!r}: a path cannot hold a NUL character")
    return text


def _stat_problem(p: Path, flag: str, text: str):
    """``os.stat`` of ``p`` (None when it does not exist), or a ConfigError for a path that
    cannot be looked at (a name too long, a loop of links, no permission)."""
    try:
        return p.stat()
    except FileNotFoundError:
        return None
    except NotADirectoryError:
        return None  # a parent is a file: found by the ancestor check
    except OSError as err:
        raise ConfigError(f"{flag} {text}: cannot be used ({err.strerror or err})") from None


def _probe(directory: Path) -> str | None:
    """Why no file can be created in ``directory`` (None: one can): create and remove one."""
    try:
        fd, name = tempfile.mkstemp(dir=directory, prefix=".uamcts-write-probe-")
    except OSError as err:
        return f"{directory} is not writable (creating a file there failed: {err.strerror or err})"
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(name)
    return None


def _check_parent(p: Path, flag: str, text: str, parents: bool) -> None:
    """The directory that will hold ``p``: it exists and takes files, or (``parents``) its
    nearest existing ancestor is a directory that takes files (the rest is created on writing)."""
    parent = p.parent if str(p.parent) else Path(".")
    ancestor = parent
    while True:
        st = _stat_problem(ancestor, flag, text)
        if st is not None:
            break
        if ancestor == ancestor.parent:
            raise ConfigError(f"{flag} {text}: no part of the path exists")
        ancestor = ancestor.parent
    if ancestor != parent and not parents:
        raise ConfigError(f"{flag} {text}: the parent directory {parent} does not exist")
    import stat as _stat

    if not _stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{flag} {text}: {ancestor} is a file, not a directory")
    problem = _probe(ancestor)
    if problem:
        raise ConfigError(f"{flag} {text}: {problem}" if ancestor == parent else
                          f"{flag} {text}: cannot create {parent}: {problem}")


def check_output_file(path, flag: str, *, suffix: str | Iterable[str] | None = None,
                      parents: bool = True) -> Path:
    """Check, before any work, that the command can write the file ``path`` given as ``flag``;
    returns it as a Path. Creates nothing.

    Refused with one :class:`ConfigError` naming the flag and the path: an empty name, a name
    without ``suffix`` (``".png"``, or several: ``(".json", ".jsonl")``), an existing directory or
    other non-file (``/dev/null``), a parent that is a file, a directory where no file can be
    created (``/proc``), and with ``parents=False`` a missing parent directory (by default
    missing parents are fine: the writers create them)."""
    text = _named(path, flag, "a file")
    p = Path(text)
    if suffix is not None:
        suffixes = (suffix,) if isinstance(suffix, str) else tuple(suffix)
        if p.suffix.lower() not in suffixes:
            raise ConfigError(f"{flag} must name a {' or '.join(suffixes)} file, got {text!r}")
    import stat as _stat

    st = _stat_problem(p, flag, text)
    if st is not None:
        if _stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"{flag} {text}: is a directory, not a file")
        if not _stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{flag} {text}: is not a regular file")
    elif text.endswith(("/", os.sep)):
        raise ConfigError(f"{flag} {text}: names a directory, not a file")
    _check_parent(p, flag, text, parents)
    return p


def check_output_dir(path, flag: str, *,
                     must_be_empty_or_resumable: str | Iterable[str] | None = None,
                     parents: bool = True) -> Path:
    """Check, before any work, that the command can write into the directory ``path`` given as
    ``flag``; returns it as a Path. Creates nothing (the command makes the directory when it
    writes).

    Refused with one :class:`ConfigError` naming the flag and the path: an empty name, an
    existing file, a directory where no file can be created, a parent that is a file (or with
    ``parents=False`` missing). ``must_be_empty_or_resumable`` names the file(s) this command
    leaves in its directory (``"results.jsonl"``, ``"dataset.json"``): an existing directory must
    then be empty or hold one of them, so that a typo (``--out .``, ``--out src``) does not
    scatter outputs into an unrelated directory."""
    text = _named(path, flag, "a directory")
    p = Path(text)
    import stat as _stat

    st = _stat_problem(p, flag, text)
    if st is None:
        _check_parent(p, flag, text, parents)
        return p
    if not _stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{flag} {text}: is a file, not a directory")
    problem = _probe(p)
    if problem:
        raise ConfigError(f"{flag} {text}: {problem}")
    if must_be_empty_or_resumable is not None:
        markers = ((must_be_empty_or_resumable,) if isinstance(must_be_empty_or_resumable, str)
                   else tuple(must_be_empty_or_resumable))
        try:
            empty = next(p.iterdir(), None) is None
        except OSError as err:
            raise ConfigError(f"{flag} {text}: cannot be read ({err.strerror or err})") from None
        if not empty and not any((p / m).exists() for m in markers):
            raise ConfigError(f"{flag} {text}: the directory is not empty and holds no "
                              f"{' or '.join(markers)} (not one this command wrote); name a new "
                              "or empty directory, or one to resume")
    return p


def output_error(path, flag: str, err: OSError) -> ConfigError:
    """An OSError while writing an output, as one line naming the flag and the path."""
    return ConfigError(f"{flag} {os.fspath(path)}: could not be written "
                       f"({err.strerror or err})")


@contextlib.contextmanager
def output_file(path, flag: str = "--out") -> Iterator[Path]:
    """``with output_file(p) as tmp: save(tmp)``: the writer writes a temporary file beside
    ``path`` with the same suffix (so that writers that go by the suffix still work), which
    replaces ``path`` when the block ends; it is removed when the block fails. Missing parent
    directories are created; an OSError becomes one line (:func:`output_error`)."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise output_error(p, flag, err) from None
    tmp = p.with_name(f".{p.stem}.tmp{os.getpid()}{p.suffix}")
    try:
        yield tmp
        os.replace(tmp, p)
    except OSError as err:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise output_error(p, flag, err) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_output_text(path, text: str, flag: str = "--out") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`output_file`)."""
    with output_file(path, flag) as tmp:
        tmp.write_text(text)
    return Path(path)


# -- the agent's arguments ---------------------------------------------------------------------
def agent_field_defaults() -> argparse.Namespace:
    """AgentConfig's defaults read off its fields, without constructing one: construction
    validates the names (the layouts' module, and with it robosuite), and that import was 3 of
    every command's first 4 seconds, only to build the parser."""
    from dataclasses import MISSING

    return argparse.Namespace(**{
        name: f.default if f.default is not MISSING else f.default_factory()
        for name, f in _DEFAULT.items()
        if f.default is not MISSING or f.default_factory is not MISSING})


def add_agent_arguments(parser: argparse.ArgumentParser, *, method: bool = True) -> None:
    d = agent_field_defaults()
    if method:
        parser.add_argument("--method", default=d.method,
                            help="wm, wm+vlm, wm+llm or full (default: full)")
    parser.add_argument("--layout", default=d.layout, help="kitchen layout (default: galley)")
    parser.add_argument("--robot", default=d.robot, help=robot_help())
    parser.add_argument("--world", default=d.world,
                        help="where actions run: physics (default) or symbolic (no physics)")
    parser.add_argument("--scorer", default=d.scorer,
                        help=f"progress scorer backend (default: {d.scorer})")
    parser.add_argument("--prior", default=d.prior, help=f"action prior backend (default: {d.prior})")
    parser.add_argument("--world-model", default=None, metavar="PATH",
                        help="world-model checkpoint (default: the shipped one)")
    parser.add_argument("--simulations", type=int, default=d.num_simulations, metavar="B",
                        help=f"simulation budget per decision, 1-{CAPS['simulations']} "
                             f"(default: {d.num_simulations})")
    parser.add_argument("--max-steps", type=int, default=None, metavar="N",
                        help=f"primitives per episode, 1-{CAPS['max_steps']} "
                             "(default: 2 x optimal plan + 10)")
    parser.add_argument("--timestep", type=float, default=None, metavar="SECONDS",
                        help="physics step, 0.0005-0.01 (default 0.004, the one the skills are "
                             "validated at; a shorter step is slower and closer to continuous "
                             "physics)")
    parser.add_argument("--grasp", default=d.grasp, choices=GRASP_MODES,
                        help="how the hand holds in physics: physical (default: friction only) "
                             "or assisted (a weld once both finger pads touch, a simulator "
                             "assist named in every result)")
    parser.add_argument("--perception", default=d.perception, choices=PERCEPTIONS,
                        help="what the agent plans from in physics: privileged (default: the "
                             "simulator's state, named so in every result) or learned (the head "
                             "and wrist RGB-D cameras through the trained perception network and "
                             "the state estimator)")
    parser.add_argument("--retry-limit", type=int, default=d.retry_limit, metavar="N",
                        help="tries of an action again after it failed in physics from the same "
                             f"observed facts, 0-{CAPS['limit']} (default: {d.retry_limit}; "
                             "0: never again)")
    parser.add_argument("--revisit-limit", type=int, default=d.revisit_limit, metavar="N",
                        help="mask an action whose imagined next facts were observed N times this "
                             f"episode, 0-{CAPS['limit']} (default: {d.revisit_limit}; 0: off)")
    parser.add_argument("--no-op-mask", choices=("on", "off"),
                        default="on" if d.mask_no_ops else "off",
                        help="mask actions the world model imagines to change nothing "
                             f"(default: {'on' if d.mask_no_ops else 'off'})")
    parser.add_argument("--planner-profile", default=d.planner_profile, choices=tuple(PROFILES),
                        help="settings laid over every method's planner preset: agent (default: "
                             "pruning, feasible rollouts, subtree reuse, adaptive stop, cache, "
                             "uncertainty scales 0.1) or paper (Algorithm 1 as written)")
    parser.add_argument("--planner", default=None, metavar="JSON",
                        help='planner config overrides over the profile, e.g. \'{"horizon": 3}\'')
    parser.add_argument("--prior-options", default=None, metavar="JSON",
                        help='keyword options of the prior backend, e.g. \'{"temperature": 3.0}\' or '
                             '\'{"mix": 0.5}\' (a weaker learned prior)')
    parser.add_argument("--scorer-options", default=None, metavar="JSON",
                        help='keyword options of the scorer backend, e.g. \'{"noise": 0.1}\' for the oracle')
    parser.add_argument("--strict-backends", action="store_true",
                        help="a backend that falls back (failed endpoint, garbage answer, open "
                             "circuit breaker) ends its episode as a backend_error instead of "
                             "planning on its fallback")


def _check_cap(flag: str, value, cap) -> None:
    if value is not None and value > cap:
        raise ConfigError(f"{flag} must be at most {cap}, got {value}")


def check_agent_arguments(args: argparse.Namespace) -> None:
    """The caps of the agent's numeric flags (:data:`CAPS`) and a finite --timestep, as one
    ConfigError naming the flag and the value. The lower bounds are AgentConfig's (which names
    the field and the value); checked here rather than by argparse so that a program building
    an AgentConfig from parsed arguments gets a ConfigError."""
    _check_cap("--simulations", args.simulations, CAPS["simulations"])
    _check_cap("--max-steps", args.max_steps, CAPS["max_steps"])
    _check_cap("--retry-limit", args.retry_limit, CAPS["limit"])
    _check_cap("--revisit-limit", args.revisit_limit, CAPS["limit"])
    timestep = getattr(args, "timestep", None)
    if timestep is not None and not math.isfinite(timestep):
        raise ConfigError(f"--timestep must be a finite number of seconds, got {timestep}")


def agent_config(args: argparse.Namespace, method: str | None = None) -> AgentConfig:
    check_agent_arguments(args)
    config = AgentConfig(
        method=method or getattr(args, "method", "full"), num_simulations=args.simulations,
        max_steps=args.max_steps, world=args.world, layout=args.layout, robot=args.robot,
        timestep=getattr(args, "timestep", None), grasp=getattr(args, "grasp", None),
        perception=getattr(args, "perception", "privileged"),
        scorer=args.scorer, prior=args.prior,
        world_model=args.world_model, retry_limit=args.retry_limit,
        revisit_limit=args.revisit_limit, mask_no_ops=args.no_op_mask == "on",
        planner_profile=getattr(args, "planner_profile", "agent"),
        planner=json_object(args.planner, "--planner", "planner config fields"),
        prior_options=json_object(getattr(args, "prior_options", None), "--prior-options",
                                   "the prior backend's keyword options"),
        scorer_options=json_object(getattr(args, "scorer_options", None), "--scorer-options",
                                    "the scorer backend's keyword options"),
        strict_backends=bool(getattr(args, "strict_backends", False)))
    if config.world == "physics":
        note_unvalidated_robot(config.robot)
    return config


def check_world_model(path: str | None) -> None:
    """A missing or damaged checkpoint is a clear error before any episode starts."""
    from uamcts.models.world_model.checkpoint import load_checkpoint

    load_checkpoint(path)


__all__ = ["CAPS", "MAX_SEED", "SEED_HELP", "add_agent_arguments", "agent_config",
           "check_agent_arguments", "check_output_dir", "check_output_file", "check_world_model",
           "float_arg", "int_arg", "json_object", "output_error", "output_file", "parse_seeds",
           "seed_arg", "seed_count", "timestep_arg", "write_output_text"]
