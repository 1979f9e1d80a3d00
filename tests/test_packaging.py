"""The mapped package layout: every folder with an __init__.py is listed in pyproject.toml."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAPPING = {"uamcts": "uamcts", "domain": "uamcts.domain", "sim": "uamcts.sim", "skills": "uamcts.skills", "models": "uamcts.models"}


def _listed_packages() -> set[str]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return set(data["tool"]["setuptools"]["packages"])


def test_every_package_folder_is_listed():
    listed = _listed_packages()
    found = set()
    for top, name in MAPPING.items():
        for init in (ROOT / top).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / top)
            found.add(".".join([name, *rel.parts]) if rel.parts else name)
    assert found <= listed, f"add to pyproject.toml packages: {sorted(found - listed)}"


def test_namespace_maps_the_top_level_folders():
    import uamcts.domain
    import uamcts.models
    import uamcts.sim
    import uamcts.skills

    assert Path(uamcts.domain.__file__).parent == ROOT / "domain"
    assert Path(uamcts.sim.__file__).parent == ROOT / "sim"
    assert Path(uamcts.skills.__file__).parent == ROOT / "skills"
    assert Path(uamcts.models.__file__).parent == ROOT / "models"
