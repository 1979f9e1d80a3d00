"""Backend keyword options are checked against the constructors before a backend is built."""

from __future__ import annotations

import pytest

from uamcts.errors import ConfigError
from uamcts.models import make_prior, make_scorer
from uamcts.models.options import accepted_options


class _Base:
    def __init__(self, *, mix: float = 0.0, cache_size: int = 8):
        self.mix, self.cache_size = mix, cache_size


class _Child(_Base):
    def __init__(self, *, temperature: float = 1.0, **kw):
        super().__init__(**kw)
        self.temperature = temperature


class _Open:
    def __init__(self, **kw):
        self.kw = kw


def test_accepted_options_follow_kw_up_the_bases():
    assert accepted_options(_Child) == ["temperature", "mix", "cache_size"]
    assert accepted_options(_Open) is None  # arbitrary keywords: nothing to check against


def test_a_misspelt_prior_option_names_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown option 'temprature' for the prior 'uniform'; valid: .*mix"):
        make_prior("uniform", temprature=2.0)


def test_a_misspelt_scorer_option_is_refused():
    with pytest.raises(ConfigError, match="unknown option 'noize' for the scorer 'oracle'"):
        make_scorer("oracle", noize=0.1)


def test_valid_options_still_build_the_backend():
    assert make_prior("uniform", mix=0.5).mix == 0.5
