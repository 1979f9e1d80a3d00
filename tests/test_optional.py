"""tests/optional.py: a missing extra skips for a user, fails where extras are required (CI)."""

import pytest
from _pytest.outcomes import Failed, Skipped

from optional import missing, need_module


def test_a_missing_extra_skips_unless_required(monkeypatch):
    monkeypatch.delenv("UAMCTS_REQUIRE_EXTRAS", raising=False)
    with pytest.raises(Skipped):
        missing("thing missing")
    with pytest.raises(Skipped):
        need_module("no_such_module_for_uamcts")
    monkeypatch.setenv("UAMCTS_REQUIRE_EXTRAS", "1")
    with pytest.raises(Failed, match="must be installed.*thing missing"):
        missing("thing missing")
    with pytest.raises(Failed, match="no_such_module_for_uamcts"):
        need_module("no_such_module_for_uamcts")
    assert need_module("json").dumps([]) == "[]"
