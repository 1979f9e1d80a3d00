"""Keyword options of a backend class, checked before it is built.

The priors and scorers pass ``**kw`` up to their base classes, so a misspelt option would
surface as a ``TypeError`` from deep inside a constructor, a string where a number belongs as a
``TypeError`` from a comparison, and a NaN would pass every range check (``nan < 0`` is False).
:func:`check_options` refuses all of these first, each as one :class:`ConfigError` line (exit
code 2 on the CLI) that names the option, what was wrong and what is valid:

* an option no constructor of the class accepts (the valid ones are listed);
* a NaN or infinite number anywhere in the options, nested dicts and lists included (JSON's
  ``NaN`` / ``Infinity`` arrive as floats);
* a secret: an option, or a key inside a nested dict (``extra_params``, ``headers``), whose name
  says it carries a credential (authorization, api_key, apikey, token, secret, password, bearer,
  ...), or a value that looks like one (``Bearer ...``, ``sk-...``). Options end up in
  config.json, result rows and logs; the key belongs in the environment, named by
  ``api_key_env``;
* a value whose type does not fit the constructor's annotation (``{"mix": "lots"}``);
* a number out of its range where the class declares one
  (:attr:`~uamcts.models.backend.ModelBackend.NUMBER_OPTIONS`: ``{"cache_size": -1}``).
"""

from __future__ import annotations

import inspect
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any

from uamcts.errors import ConfigError

#: words of an option name that say it holds a credential
SECRET_WORDS = frozenset({"authorization", "auth", "apikey", "token", "secret", "password", "passwd",
                          "bearer", "credential", "credentials", "cookie"})
#: values that look like a credential
_SECRET_VALUE = re.compile(r"^\s*bearer\s+[A-Za-z0-9._~+/-]{8,}=*\s*$|\bsk-[A-Za-z0-9_-]{8,}", re.I)
_WORD = re.compile(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+")


def secret_name(name: object) -> bool:
    """Whether an option or header name says it carries a credential.

    Names ending in ``_env`` hold the NAME of an environment variable and are fine
    (``api_key_env``); ``max_tokens`` is a count, not a token.
    """
    if not isinstance(name, str):
        return False
    if name.lower().endswith("_env"):
        return False
    words = [w.lower() for w in _WORD.findall(name)]
    if any(w in SECRET_WORDS for w in words):
        return True
    joined = "".join(words)
    return "apikey" in joined or "accesskey" in joined or "privatekey" in joined


def _secret_value(value: object) -> bool:
    return isinstance(value, str) and bool(_SECRET_VALUE.search(value))


def refuse_secrets(path: str, value: Any) -> None:
    """ConfigError if ``value`` (an option called ``path``) is or holds a secret; never echoes it."""
    if secret_name(path.rsplit(".", 1)[-1].split("[", 1)[0]) or _secret_value(value):
        raise ConfigError(
            f"option {path!r} looks like a secret (an API key, token or password); secrets are never "
            "passed as options (they would be written to config.json and logs): export the key in an "
            "environment variable and give its NAME as api_key_env")
    if isinstance(value, Mapping):
        for k, v in value.items():
            refuse_secrets(f"{path}.{k}", v)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            refuse_secrets(f"{path}[{i}]", v)


def refuse_non_finite(path: str, value: Any) -> None:
    """ConfigError if ``value`` is, or holds, a NaN or infinite number."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"option {path!r} is {value!r}: every number in backend options must be finite")
    if isinstance(value, Mapping):
        for k, v in value.items():
            refuse_non_finite(f"{path}.{k}", v)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            refuse_non_finite(f"{path}[{i}]", v)


def _inits(cls: type):
    """The ``__init__`` functions ``cls(...)`` runs through, following ``**kw`` up the bases;
    the flag says whether the last one still takes arbitrary keywords."""
    out = []
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        out.append(init)
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            return out, False
    return out, True


def accepted_options(cls: type) -> list[str] | None:
    """The keyword names ``cls(...)`` accepts, following ``**kw`` up the base classes; None if
    some constructor takes arbitrary keywords that no base class names."""
    names: list[str] = []
    inits, open_ended = _inits(cls)
    for init in inits:
        for p in inspect.signature(init).parameters.values():
            if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in names:
                names.append(p.name)
    return None if open_ended else names  # object.__init__ reached through **kw: be permissive


def option_types(cls: type) -> dict[str, Any]:
    """Each accepted option's annotation (the most derived constructor's), where it resolves."""
    hints: dict[str, Any] = {}
    for init in _inits(cls)[0]:
        try:
            h = typing.get_type_hints(init)
        except Exception:  # noqa: BLE001 - an annotation that does not resolve is not checked
            continue
        for name, t in h.items():
            if name != "return":
                hints.setdefault(name, t)
    return hints


_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string", dict: "a JSON object",
          list: "a list", tuple: "a list", type(None): "null"}


def _fits(value: Any, t: Any) -> bool | None:
    """Whether ``value`` fits the annotation ``t``; None where ``t`` is not one checked here."""
    if t is Any or t is object:
        return True
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        verdicts = [_fits(value, a) for a in typing.get_args(t)]
        if any(v is True for v in verdicts):
            return True
        return None if any(v is None for v in verdicts) else False
    if origin is not None:
        t = origin
    if t is type(None):
        return value is None
    if t is bool:
        return isinstance(value, bool)
    if t is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if t is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if t is str:
        return isinstance(value, str)
    if t in (dict, Mapping):
        return isinstance(value, Mapping)
    if t in (list, tuple):
        return isinstance(value, (list, tuple))
    return None  # a class (an embedder, a server object), a path type, a callable: not checked


def _describe(t: Any) -> str:
    origin = typing.get_origin(t)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(dict.fromkeys(_describe(a) for a in typing.get_args(t)))
    base = origin or t
    return _WORDS.get(base, getattr(base, "__name__", str(base)))


def check_options(kind: str, name: str, cls: type, options: dict[str, Any]) -> None:
    """Refuse options ``cls(**options)`` cannot take well; see the module docstring."""
    for k, v in options.items():
        refuse_secrets(str(k), v)
        refuse_non_finite(str(k), v)
    valid = accepted_options(cls)
    if valid is not None:
        unknown = [k for k in options if k not in valid]
        if unknown:
            raise ConfigError(f"unknown option {', '.join(map(repr, unknown))} for the {kind} {name!r}; "
                              f"valid: {', '.join(valid)}")
    hints = option_types(cls)
    for k, v in options.items():
        t = hints.get(k)
        if t is not None and _fits(v, t) is False:
            raise ConfigError(f"option {k!r} of the {kind} {name!r} must be {_describe(t)}, "
                              f"got {v!r} ({type(v).__name__})")
    check_values = getattr(cls, "check_option_values", None)  # ranges: ModelBackend.NUMBER_OPTIONS
    if callable(check_values):
        check_values(options)


__all__ = ["SECRET_WORDS", "accepted_options", "check_options", "option_types", "refuse_non_finite",
           "refuse_secrets", "secret_name"]
