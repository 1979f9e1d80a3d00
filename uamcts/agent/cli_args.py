"""Arguments shared by `uamcts plan`, `eval` and `demo`, and the AgentConfig they build."""

from __future__ import annotations

import argparse
import json

from uamcts.agent.config import AgentConfig
from uamcts.errors import ConfigError
from uamcts.scenes.robots import note_unvalidated_robot, robot_help

_DEFAULT = AgentConfig.__dataclass_fields__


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
    parser.add_argument("--simulations", type=int, default=d.num_simulations,
                        help=f"simulation budget per decision (default: {d.num_simulations})")
    parser.add_argument("--max-steps", type=int, default=None,
                        help="primitives per episode (default: 2 x optimal plan + 10)")
    parser.add_argument("--timestep", type=float, default=None, metavar="SECONDS",
                        help="physics step (default 0.004, the validated one; 0.0005-0.01; 0.002 "
                             "gives the physics of the tables before the fifteenth session)")
    parser.add_argument("--retry-limit", type=int, default=d.retry_limit, metavar="N",
                        help="tries of an action again after it failed in physics from the same "
                             f"observed facts (default: {d.retry_limit}; 0: never again)")
    parser.add_argument("--revisit-limit", type=int, default=d.revisit_limit, metavar="N",
                        help="mask an action whose imagined next facts were observed N times this "
                             f"episode (default: {d.revisit_limit}; 0: off)")
    parser.add_argument("--no-op-mask", choices=("on", "off"),
                        default="on" if d.mask_no_ops else "off",
                        help="mask actions the world model imagines to change nothing "
                             f"(default: {'on' if d.mask_no_ops else 'off'})")
    parser.add_argument("--planner", default=None, metavar="JSON",
                        help='planner config overrides, e.g. \'{"horizon": 3}\'')
    parser.add_argument("--prior-options", default=None, metavar="JSON",
                        help='keyword options of the prior backend, e.g. \'{"temperature": 3.0}\' or '
                             '\'{"mix": 0.5}\' (a weaker learned prior)')
    parser.add_argument("--scorer-options", default=None, metavar="JSON",
                        help='keyword options of the scorer backend, e.g. \'{"noise": 0.1}\' for the oracle')


def json_object(text: str | None, flag: str, what: str) -> dict:
    """A command-line JSON object (``{}`` when the flag is absent), or one clear ConfigError."""
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{flag} must be a JSON object: {err}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{flag} must be a JSON object of {what}")
    return value


def agent_config(args: argparse.Namespace, method: str | None = None) -> AgentConfig:
    config = AgentConfig(
        method=method or getattr(args, "method", "full"), num_simulations=args.simulations,
        max_steps=args.max_steps, world=args.world, layout=args.layout, robot=args.robot,
        timestep=getattr(args, "timestep", None), scorer=args.scorer, prior=args.prior,
        world_model=args.world_model, retry_limit=args.retry_limit,
        revisit_limit=args.revisit_limit, mask_no_ops=args.no_op_mask == "on",
        planner=json_object(args.planner, "--planner", "planner config fields"),
        prior_options=json_object(getattr(args, "prior_options", None), "--prior-options",
                                   "the prior backend's keyword options"),
        scorer_options=json_object(getattr(args, "scorer_options", None), "--scorer-options",
                                    "the scorer backend's keyword options"))
    if config.world == "physics":
        note_unvalidated_robot(config.robot)
    return config


def check_world_model(path: str | None) -> None:
    """A missing or damaged checkpoint is a clear error before any episode starts."""
    from uamcts.models.world_model.checkpoint import load_checkpoint

    load_checkpoint(path)


__all__ = ["add_agent_arguments", "agent_config", "check_world_model"]
