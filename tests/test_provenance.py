"""uamcts.provenance: the code a result came from."""

from __future__ import annotations

import re
import subprocess

import pytest

from uamcts import __version__, provenance


@pytest.fixture
def root(tmp_path, monkeypatch):
    """A fake source checkout for the module to look at (its cache cleared either side)."""
    monkeypatch.setattr(provenance, "_ROOT", tmp_path)
    provenance.code_version.cache_clear()
    yield tmp_path
    provenance.code_version.cache_clear()


def git(root, *args):
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


def test_outside_a_checkout_only_the_version_is_known(root):
    assert provenance.code_version() == {"version": __version__, "commit": None, "dirty": None}
    assert provenance.code_label() == f"uamcts {__version__}"


def test_a_repository_that_only_encloses_the_package_is_not_read(root):
    git(root, "init", "-q")  # a git repository, but no pyproject.toml naming uamcts
    assert provenance.code_version()["commit"] is None


def test_a_checkout_gives_its_commit_and_whether_tracked_files_changed(root):
    (root / "pyproject.toml").write_text('[project]\nname = "uamcts"\n')
    git(root, "init", "-q")
    git(root, "add", "pyproject.toml")
    git(root, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    info = provenance.code_version()
    assert re.fullmatch(r"[0-9a-f]{40}", info["commit"]) and info["dirty"] is False
    assert provenance.code_label() == info["commit"][:12]
    (root / "notes.txt").write_text("untracked files do not count")
    provenance.code_version.cache_clear()
    assert provenance.code_version()["dirty"] is False
    (root / "pyproject.toml").write_text('[project]\nname = "uamcts"\nversion = "9"\n')
    provenance.code_version.cache_clear()
    assert provenance.code_version()["dirty"] is True
    assert provenance.code_label().endswith("+dirty")


def test_no_git_program_is_no_commit(root, monkeypatch):
    (root / "pyproject.toml").write_text('[project]\nname = "uamcts"\n')
    (root / ".git").mkdir()
    monkeypatch.setenv("PATH", str(root / "nowhere"))
    assert provenance.code_version()["commit"] is None
