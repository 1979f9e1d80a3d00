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


# -- values: NaN, types, ranges (one ConfigError naming the option, never a raw traceback) ----------


@pytest.mark.parametrize("options, words", [
    ({"mix": float("nan")}, r"option 'mix' is nan"),
    ({"mix": float("inf")}, r"option 'mix' is inf"),
    ({"temperature": float("-inf")}, r"option 'temperature' is -inf"),
])
def test_non_finite_numbers_are_refused(options, words):
    with pytest.raises(ConfigError, match=words):
        make_prior("learned", **options)


def test_non_finite_numbers_inside_nested_options_are_refused():
    import json

    opts = json.loads('{"base_url": "http://127.0.0.1:9/v1", "model": "m", '
                      '"extra_params": {"logit_bias": {"42": NaN}, "stop": [1, Infinity]}}')
    with pytest.raises(ConfigError, match=r"option 'extra_params\.logit_bias\.42' is nan"):
        make_prior("openai", **opts)
    with pytest.raises(ConfigError, match=r"extra_params\.stop\[1\]' is inf"):
        make_scorer("openai", base_url="http://127.0.0.1:9/v1", model="m", extra_params={"stop": [1, float("inf")]})


@pytest.mark.parametrize("name, options, words", [
    ("uniform", {"mix": "lots"}, r"option 'mix' of the prior 'uniform' must be a number, got 'lots' \(str\)"),
    ("learned", {"temperature": True}, r"option 'temperature' .* must be a number, got True"),
    ("uniform", {"cache_size": "big"}, r"option 'cache_size' .* must be an integer"),
    ("uniform", {"cache_size": -1}, r"option 'cache_size' must be an integer >= 0, got -1"),
    ("uniform", {"max_failures": 1.5}, r"option 'max_failures' .* must be an integer"),
    ("uniform", {"cooldown_s": -3}, r"option 'cooldown_s' must be a finite number >= 0"),
    ("uniform", {"strict": "yes"}, r"option 'strict' .* must be true or false"),
    ("embedding", {"query": 3}, r"option 'query' .* must be a string"),
])
def test_ill_typed_or_out_of_range_prior_options_are_config_errors(name, options, words):
    with pytest.raises(ConfigError, match=words):
        make_prior(name, **options)


@pytest.mark.parametrize("options, words", [
    ({"noise": "high"}, r"option 'noise' of the scorer 'oracle' must be a number"),
    ({"fallback_phi": None}, r"option 'fallback_phi' .* must be a number, got None"),
    ({"cache_size": -5}, r"option 'cache_size' must be an integer >= 0"),
])
def test_ill_typed_scorer_options_are_config_errors(options, words):
    with pytest.raises(ConfigError, match=words):
        make_scorer("oracle", **options)


def test_direct_construction_checks_ranges_too():
    from uamcts.models.priors.uniform import UniformPriorBackend
    from uamcts.models.scorers.oracle import OracleScorer

    with pytest.raises(ConfigError, match="cache_size"):
        UniformPriorBackend(cache_size=-1)
    with pytest.raises(ConfigError, match="mix"):
        UniformPriorBackend(mix="lots")
    with pytest.raises(ConfigError, match="fallback_phi"):
        OracleScorer(fallback_phi="half")


def test_optional_and_union_annotations_accept_their_members():
    p = make_prior("openai", base_url="http://127.0.0.1:9/v1", model="m", floor=None, extra_params={"stop": ["\n"]})
    assert p.floor is None and p.extra_params == {"stop": ["\n"]}
    assert make_prior("uniform", mix=1).mix == 1.0  # an integer is a number


@pytest.mark.parametrize("name, secret", [
    ("api_key", False), ("apiKey", False), ("x-api-key", False), ("Authorization", False),
    ("access_token", False), ("client_secret", False), ("password", False), ("bearer", False),
    ("api_key_env", True), ("max_tokens", True), ("answer_tokens", True), ("top_logprobs", True),
    ("tokenizer_dir", True), ("author", True),
])
def test_secret_names(name, secret):
    from uamcts.models.options import secret_name

    assert secret_name(name) is not secret


@pytest.mark.parametrize("kind, name, options, words", [
    ("prior", "uniform", {"cache_size": -1}, "cache_size"),
    ("prior", "learned", {"mix": 1.5}, r"'mix' must be a finite number in \[0, 1\]"),
    ("prior", "openai", {"timeout": 0}, "timeout"),
    ("prior", "openai", {"top_logprobs": 50}, r"in \[1, 20\]"),
    ("scorer", "openai", {"max_workers": 0}, "max_workers"),
    ("scorer", "oracle", {"noise": -0.1}, "noise"),
    ("scorer", "learned", {"fallback_phi": 2}, "fallback_phi"),
])
def test_ranges_are_checked_before_a_backend_is_built(kind, name, options, words):
    """check_options alone (what AgentConfig runs before any episode) refuses them."""
    from uamcts.models.options import check_options
    from uamcts.models.priors.base import prior_class
    from uamcts.models.scorers.base import scorer_class

    cls = (prior_class if kind == "prior" else scorer_class)(name)
    with pytest.raises(ConfigError, match=words):
        check_options(kind, name, cls, options)
