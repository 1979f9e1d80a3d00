"""Keyword options of a backend class, checked before it is built.

The priors and scorers pass ``**kw`` up to their base classes, so a misspelt option would
surface as a ``TypeError`` from deep inside a constructor. :func:`check_options` names the
option and the valid ones instead (one line on the CLI, exit code 2).
"""

from __future__ import annotations

import inspect
from typing import Any

from uamcts.errors import ConfigError


def accepted_options(cls: type) -> list[str] | None:
    """The keyword names ``cls(...)`` accepts, following ``**kw`` up the base classes; None if
    some constructor takes arbitrary keywords that no base class names."""
    names: list[str] = []
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        for p in params:
            if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in names:
                names.append(p.name)
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return names
    return None  # object.__init__ reached through **kw: accepts nothing more, but be permissive


def check_options(kind: str, name: str, cls: type, options: dict[str, Any]) -> None:
    valid = accepted_options(cls)
    if valid is None:
        return
    unknown = [k for k in options if k not in valid]
    if unknown:
        raise ConfigError(f"unknown option {', '.join(map(repr, unknown))} for the {kind} {name!r}; "
                          f"valid: {', '.join(valid)}")
