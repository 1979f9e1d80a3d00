"""Which code produced a result: the package version and, in a source checkout, its git commit.

A results directory is resumed across runs, commits and machines; what it must not do silently is
mix episodes of two versions of the physics or the planner in one table. Every row of an
evaluation carries :func:`code_label`, and the report lists the labels it found.

The commit is read only where the package is a source checkout (``pyproject.toml`` naming
uamcts beside the package), never from a repository that merely encloses an installed copy
(a virtual environment inside a checkout). ``+dirty`` means tracked files differed from the
commit when the run started.
"""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

from uamcts import __version__

_ROOT = Path(__file__).resolve().parent.parent
#: git is asked with this timeout (seconds): a hung filesystem must not hold up a sweep
GIT_TIMEOUT_S = 5.0


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(_ROOT), *args], capture_output=True, text=True,
                             timeout=GIT_TIMEOUT_S, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def _is_source_checkout(root: Path) -> bool:
    try:
        text = (root / "pyproject.toml").read_text()
    except OSError:
        return False
    return 'name = "uamcts"' in text and (root / ".git").exists()


@functools.lru_cache(maxsize=1)
def code_version() -> dict[str, object]:
    """``{"version": "0.1.0", "commit": "<40 hex>" | None, "dirty": bool | None}``."""
    if not _is_source_checkout(_ROOT):
        return {"version": __version__, "commit": None, "dirty": None}
    commit = _git("rev-parse", "HEAD")
    if not commit:
        return {"version": __version__, "commit": None, "dirty": None}
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {"version": __version__, "commit": commit,
            "dirty": None if status is None else bool(status)}


def code_label(info: dict[str, object] | None = None) -> str:
    """A short name for :func:`code_version`: ``"5746044a1b2c"``, ``"5746044a1b2c+dirty"``, or
    ``"uamcts 0.1.0"`` outside a checkout."""
    info = code_version() if info is None else info
    if not info.get("commit"):
        return f"uamcts {info['version']}"
    return str(info["commit"])[:12] + ("+dirty" if info.get("dirty") else "")


__all__ = ["GIT_TIMEOUT_S", "code_label", "code_version"]
