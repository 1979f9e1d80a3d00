"""Secrets out of what a sweep writes: one function, :func:`redact`, applied by every writer of
``config.json``, ``invocations.jsonl`` and ``table.md``.

Backend options reach those files whole (the resolved configuration, the command line that
reproduces the sweep), and an option such as ``{"headers": {"Authorization": "Bearer ..."}}`` or
``{"extra_params": {"api_key": "sk-..."}}`` would be kept beside results that are meant to be
shared. The model layer refuses such options; this is the second line, for whatever gets past
it: a value under a secret-looking key, in a dict at any depth or inside a JSON text (the
command line), becomes :data:`REDACTED`, and so does the token after ``Bearer``.

A key is secret when one of its words (split at ``_``, ``-``, ``.``, spaces and camelCase) is
authorization, token, secret, password, bearer or apikey, or two of them read "api key":
``api_key``, ``X-Api-Key``, ``apiKey``, ``access_token``, ``client_secret``. Words are whole:
``max_tokens`` is no secret.
"""

from __future__ import annotations

import re
from typing import Any

REDACTED = "***redacted***"

_SECRET_WORDS = frozenset({"authorization", "token", "secret", "password", "bearer", "apikey"})
_WORDS = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|[0-9]+")


def is_secret_key(key: Any) -> bool:
    if not isinstance(key, str):
        return False
    words = [w.lower() for w in _WORDS.findall(key)]
    if any(w in _SECRET_WORDS for w in words):
        return True
    return any(a == "api" and b == "key" for a, b in zip(words, words[1:]))


# "key": value inside JSON (or Python-ish) text: a quoted key, then a quoted string or a bare word
# (never an object or a list: the pairs inside one are matched one by one)
_PAIR = re.compile(r"""(?P<q>["'])(?P<key>[^"'\\]{1,80})(?P=q)(?P<sep>\s*:\s*)"""
                   r"""(?P<value>"(?:[^"\\]|\\.)*"|'(?:[^'\\]|\\.)*'|[^\s,}\]{\[]+)""")
_BEARER = re.compile(r"(?i)\b(bearer)(\s+)([A-Za-z0-9._~+/=-]+)")


def _redact_text(text: str) -> str:
    def pair(m: re.Match) -> str:
        if not is_secret_key(m.group("key")):
            return m.group(0)
        value = m.group("value")
        quote = value[0] if value[:1] in ("'", '"') else '"'
        return f"{m.group('q')}{m.group('key')}{m.group('q')}{m.group('sep')}{quote}{REDACTED}{quote}"

    text = _PAIR.sub(pair, text)
    return _BEARER.sub(lambda m: m.group(1) + m.group(2) + REDACTED, text)


def redact(value: Any) -> Any:
    """``value`` with every secret replaced by :data:`REDACTED`: dicts (at any depth: the value
    of a secret key, whatever it is), lists and tuples are copied, strings have their secret
    ``"key": value`` pairs and ``Bearer`` tokens replaced; anything else is returned as is."""
    if isinstance(value, dict):
        return {k: (REDACTED if is_secret_key(k) else redact(v)) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(redact(v) for v in value)
    if isinstance(value, str):
        return _redact_text(value)
    return value


__all__ = ["REDACTED", "is_secret_key", "redact"]
