"""Secrets out of what a sweep writes (uamcts.agent.redact)."""

from __future__ import annotations

import json

import pytest

from uamcts.agent.redact import REDACTED, is_secret_key, redact


@pytest.mark.parametrize("key", ["api_key", "API_KEY", "apikey", "ApiKey", "apiKey", "X-Api-Key",
                                 "OPENAI_API_KEY", "Authorization", "authorization", "token",
                                 "access_token", "Token", "client_secret", "secret", "password",
                                 "Password", "bearer", "proxy.password"])
def test_secret_keys(key):
    assert is_secret_key(key)


@pytest.mark.parametrize("key", ["max_tokens", "top_logprobs", "temperature", "model", "keys",
                                 "api_base", "base_url", "headers", "extra_params", "mix", 3, None])
def test_keys_that_are_no_secret(key):
    assert not is_secret_key(key)


def test_secrets_are_redacted_anywhere_in_nested_dicts_and_lists():
    config = {"agent": {"full": {"prior_options": {
        "extra_params": {"api_key": "sk-live-123", "max_tokens": 16},
        "headers": {"Authorization": "Bearer sk-live-123", "Accept": "json"},
        "models": [{"token": {"nested": "x"}}, "plain"],
        "temperature": 0.5}}}, "seeds": [0, 1]}
    out = redact(config)
    assert "sk-live-123" not in json.dumps(out)
    opts = out["agent"]["full"]["prior_options"]
    assert opts["extra_params"] == {"api_key": REDACTED, "max_tokens": 16}
    assert opts["headers"] == {"Authorization": REDACTED, "Accept": "json"}
    assert opts["models"] == [{"token": REDACTED}, "plain"] and opts["temperature"] == 0.5
    assert out["seeds"] == [0, 1]
    assert config["agent"]["full"]["prior_options"]["extra_params"]["api_key"] == "sk-live-123"


def test_secrets_in_text_a_command_line_or_markdown():
    cmd = ("uamcts eval --prior openai --prior-options '{\"extra_params\": {\"api_key\": \"sk-1\", "
           "\"max_tokens\": 8}, \"Token\": 42}' --scorer-options \"{'password': 'hunter2'}\"")
    out = redact(cmd)
    for secret in ("sk-1", "hunter2", "42"):
        assert secret not in out
    assert '"max_tokens": 8' in out and out.count(REDACTED) == 3
    assert redact("headers: Authorization: Bearer abc.DEF-123") == \
        f"headers: Authorization: Bearer {REDACTED}"
    text = "| full | 100% / 64 / 0% |\nEpisodes per method: full 10.\n"
    assert redact(text) == text  # a table without secrets is left exactly as it was
    assert redact(redact(cmd)) == redact(cmd)


def test_other_values_pass_through():
    assert redact(3) == 3 and redact(None) is None and redact(("a", {"secret": 1})) == ("a", {"secret": REDACTED})
