"""The JSON-over-HTTP client: retries, backoff, 429/5xx, timeouts, garbage, keys never shown."""

from __future__ import annotations

import base64
import io
import time

import numpy as np
import pytest

from uamcts.errors import BackendError, ConfigError
from uamcts.models.http import ChatClient, HttpClient, HttpError, choice_text, png_data_url, user_message


def client(url, **kw):
    kw.setdefault("sleep", lambda s: None)
    kw.setdefault("timeout", 2.0)
    return HttpClient(url, **kw)


def test_post_json_success(fake_openai):
    R = fake_openai.Reply
    fake_openai.replies = [R({"ok": 1})]
    c = client(fake_openai.url)
    assert c.post_json("chat/completions", {"a": 1}) == {"ok": 1}
    path, headers, body = fake_openai.requests[0]
    assert path == "/v1/chat/completions" and body == {"a": 1}
    assert "Authorization" not in headers
    assert c.stats == {"requests": 1, "attempts": 1, "retries": 0, "failures": 0}


def test_500_is_retried_then_succeeds(fake_openai):
    R = fake_openai.Reply
    fake_openai.replies = [R({"e": 1}, 500), R({"e": 1}, 503), R({"ok": 1})]
    sleeps = []
    c = client(fake_openai.url, retries=3, backoff=0.1, sleep=sleeps.append)
    assert c.post_json("x", {}) == {"ok": 1}
    assert c.stats["retries"] == 2 and len(fake_openai.requests) == 3
    assert sleeps[0] >= 0.1 and sleeps[1] >= 0.2  # exponential backoff


def test_429_honours_retry_after_within_cap(fake_openai):
    R = fake_openai.Reply
    fake_openai.replies = [R({"e": "slow down"}, 429, {"Retry-After": "1"}), R({"ok": 1})]
    sleeps = []
    c = client(fake_openai.url, backoff=0.01, max_retry_after=2.0, sleep=sleeps.append)
    assert c.post_json("x", {}) == {"ok": 1}
    assert sleeps == [pytest.approx(1.0)]


def test_429_asking_for_more_than_the_cap_or_the_deadline_fails_at_once(fake_openai):
    R = fake_openai.Reply
    sleeps = []
    for wait, cap in (("3", 2.0), ("5", 60.0)):  # over max_retry_after; over the 2 s timeout
        fake_openai.replies = [R({"e": "slow down"}, 429, {"Retry-After": wait}), R({"ok": 1})]
        fake_openai.requests.clear()
        c = client(fake_openai.url, backoff=0.01, max_retry_after=cap, sleep=sleeps.append)
        with pytest.raises(HttpError) as e:
            c.post_json("x", {})
        assert e.value.kind == "http_429" and e.value.retry_after == float(wait)
        assert len(fake_openai.requests) == 1
    assert sleeps == []


def test_retry_after_as_an_http_date():
    from email.utils import formatdate

    from uamcts.models.http import parse_retry_after

    assert parse_retry_after(formatdate(time.time() + 100, usegmt=True)) == pytest.approx(100, abs=2)
    assert parse_retry_after("soon") is None and parse_retry_after("-5") == 0.0


def test_persistent_5xx_and_429_end_in_typed_errors(fake_openai):
    R = fake_openai.Reply
    fake_openai.replies = [R({"e": 1}, 500)]
    c = client(fake_openai.url, retries=2)
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "http_5xx" and e.value.status == 500
    assert isinstance(e.value, BackendError)
    assert len(fake_openai.requests) == 3 and c.stats["failures"] == 1
    fake_openai.replies = [R({"e": 1}, 429)]
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "http_429"


def test_4xx_and_garbage_are_not_retried(fake_openai):
    R = fake_openai.Reply
    fake_openai.replies = [R({"e": "bad"}, 400)]
    c = client(fake_openai.url, retries=3)
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "http_4xx" and len(fake_openai.requests) == 1
    fake_openai.replies = [R(b"<html>not json")]
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "bad_json" and len(fake_openai.requests) == 2
    fake_openai.replies = [R([1, 2])]
    with pytest.raises(HttpError, match="not a JSON object"):
        c.post_json("x", {})


def test_timeout_is_bounded(fake_openai):
    fake_openai.replies = [fake_openai.Reply({"ok": 1}, delay=1.5)]
    c = client(fake_openai.url, timeout=0.2, retries=1)
    t = time.monotonic()
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "timeout"
    assert time.monotonic() - t < 1.4


def test_server_down(dead_url):
    c = client(dead_url, retries=1)
    with pytest.raises(HttpError) as e:
        c.get_json("models")
    assert e.value.kind == "connection" and c.stats["attempts"] == 2


def test_api_key_from_env_only_and_never_shown(fake_openai, monkeypatch):
    secret = "sk-test-0123456789abcdef"
    monkeypatch.setenv("UAMCTS_TEST_KEY", secret)

    def echo(payload, headers):  # a server that echoes the header in an error body
        return fake_openai.Reply({"error": headers.get("Authorization")}, status=401)

    fake_openai.handler = echo
    c = client(fake_openai.url, api_key_env="UAMCTS_TEST_KEY")
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert fake_openai.requests[0][1]["Authorization"] == f"Bearer {secret}"
    assert secret not in str(e.value) and "***" in str(e.value)
    assert secret not in repr(c) and "UAMCTS_TEST_KEY" in repr(c)
    assert all(secret not in str(v) for v in vars(c).values())
    with pytest.raises(ConfigError, match="not set"):
        client(fake_openai.url, api_key_env="UAMCTS_TEST_KEY_UNSET")
    with pytest.raises(ConfigError):
        client(fake_openai.url, headers={"Authorization": "Bearer x"})


@pytest.mark.parametrize("url", ["", "ftp://x", "localhost:8000", "http://user:pw@127.0.0.1:1/v1"])
def test_bad_endpoints_are_config_errors(url):
    with pytest.raises(ConfigError):
        HttpClient(url)


def test_png_data_url_round_trip():
    from PIL import Image

    rgb = (np.arange(4 * 6 * 3) % 256).astype(np.uint8).reshape(4, 6, 3)
    url = png_data_url(rgb)
    assert url.startswith("data:image/png;base64,")
    back = np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))
    np.testing.assert_array_equal(back, rgb)
    msg = user_message("hi", rgb)
    assert msg["content"][1]["image_url"]["url"] == url
    assert user_message("hi") == {"role": "user", "content": "hi"}


def test_chat_client_samples_n_and_seed_loop(fake_openai):
    chat = fake_openai.chat_reply
    fake_openai.replies = [fake_openai.Reply(chat(["a", "b"]))]  # asked n=3, gives 2: topped up
    c = ChatClient(fake_openai.url, "m", sleep=lambda s: None)
    out = c.samples([{"role": "user", "content": "q"}], 3, supports_n=True, seed=5)
    assert len(out) == 3 and fake_openai.requests[0][2]["n"] == 3
    assert fake_openai.requests[1][2]["seed"] == 7 and "n" not in fake_openai.requests[1][2]
    fake_openai.requests.clear()
    c.samples([{"role": "user", "content": "q"}], 3, supports_n=False, seed=0)
    assert [r[2]["seed"] for r in fake_openai.requests] == [0, 1, 2]
    fake_openai.replies = [fake_openai.Reply({"choices": []})]
    with pytest.raises(HttpError, match="no choices"):
        c.complete([])
    with pytest.raises(HttpError) as e:
        choice_text(chat("x", refusal="I cannot help with that")["choices"][0])
    assert e.value.kind == "refusal"
    with pytest.raises(ConfigError):
        ChatClient(fake_openai.url, "")


def test_an_endpoint_query_is_kept_but_secrets_in_it_are_refused(fake_openai):
    fake_openai.replies = [fake_openai.Reply({"ok": 1})]
    c = client(fake_openai.url + "?api-version=2024-02-01")
    assert c.post_json("chat/completions", {}) == {"ok": 1}
    assert fake_openai.requests[0][0] == "/v1/chat/completions?api-version=2024-02-01"
    for q in ("key=AIzaSy123", "api_key=x", "access_token=x", "sig=abc"):
        with pytest.raises(ConfigError, match="api_key_env") as e:
            client(fake_openai.url + "?" + q)
        assert q.split("=")[1] not in str(e.value)


def test_a_key_in_a_header_option_is_refused():
    for name in ("Authorization", "X-Api-Key", "api-key", "Cookie"):
        with pytest.raises(ConfigError, match="api_key_env"):
            HttpClient("http://127.0.0.1:9/v1", headers={name: "v"})
    assert HttpClient("http://127.0.0.1:9/v1", headers={"X-Title": "uamcts"})._headers == {"X-Title": "uamcts"}
