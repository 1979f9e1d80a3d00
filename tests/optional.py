"""Tests that need an optional extra: skipped for a user who installed fewer extras
(``UAMCTS_EXTRAS=dev bash scripts/install.sh``), failed where every extra must be there.

``.ci/run`` sets ``UAMCTS_REQUIRE_EXTRAS=1``: CI installs every extra, so a missing one is a
broken install step, not a reason to skip.
"""

from __future__ import annotations

import os

import pytest


def required() -> bool:
    return os.environ.get("UAMCTS_REQUIRE_EXTRAS", "") not in ("", "0")


def missing(reason: str, *, module_level: bool = False) -> None:
    """Skip (or, where extras are required, fail) because ``reason``."""
    if required():
        pytest.fail(f"an extra that must be installed is missing: {reason}", pytrace=False)
    pytest.skip(reason, allow_module_level=module_level)


def need_module(name: str, *, module_level: bool = False):
    """``pytest.importorskip``, failing instead where extras are required."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError as err:
        missing(f"{name} is not installed ({err})", module_level=module_level)


__all__ = ["missing", "need_module", "required"]
