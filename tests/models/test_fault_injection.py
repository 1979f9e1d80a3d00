"""Fault injection: the openai prior and scorer against a server that misbehaves in every way.

Each test asserts a bounded time, the fallback counted with its reason in ``usage()``, and that
the API key appears in no exception text, log record or file. The server is
:mod:`fault_server` (127.0.0.1 only; every handler loop bounded).
"""

from __future__ import annotations

import json
import logging
import os
import time
import traceback

import numpy as np
import pytest
from fault_server import fault_server, redirect_target  # noqa: F401 - fixtures

from uamcts.errors import BackendError, ConfigError
from uamcts.models import Observation, make_prior, make_scorer
from uamcts.models.backend import BackendFallbackError
from uamcts.models.http import HttpClient, HttpError
from uamcts.domain.state import State
from uamcts.domain.vocabulary import action

KEY = "sk-test-SECRET123"
KEY_ENV = "UAMCTS_TEST_KEY"
TIMEOUT = 2.0
#: what a call with a 2 s timeout may take at most, retries and a loaded machine included
BOUND = 3 * TIMEOUT

FEW = [action(n) for n in ("navigate(cabinet)", "open(cabinet)", "pickup(mug)", "open(microwave)",
                           "put(microwave)", "close(microwave)")]

#: mode -> the kind the HTTP client raises (and the backends count)
HTTP_KINDS = {
    "garbage": "bad_json",
    "invalid_json": "bad_json",
    "429_short": "http_429",
    "429_long": "http_429",
    "500_echo": "http_5xx",
    "close": "connection",
    "cut": "incomplete",
    "trickle": "timeout",
    "trickle_body": "timeout",
    "hang": "timeout",
    "redirect": "redirect",
    "huge": "too_large",
    "huge_chunked": "too_large",
}
#: what the prior counts where the answer is HTTP-valid JSON but not a usable answer
PRIOR_REASONS = {**HTTP_KINDS, "error_json": "api_error", "nan": "no_label"}
SCORER_REASONS = {**HTTP_KINDS, "error_json": "api_error", "nan": "unparsed"}


@pytest.fixture(autouse=True)
def secret_key(monkeypatch):
    monkeypatch.setenv(KEY_ENV, KEY)


def endpoint(srv, **kw):
    return {"base_url": srv.url, "model": "m", "api_key_env": KEY_ENV, "timeout": TIMEOUT, "retries": 2,
            "backoff": 0.05, **kw}


def states(n):
    """n states with distinct fact vectors (distinct cache keys)."""
    spots = ["at(sink)", "at(fridge)", "at(cabinet)", "at(microwave)", "at(stove)", "at(drawer)",
             "at(dining_table)", "at(trash_can)"]
    objs = ["in(mug,cabinet)", "on(apple,dining_table)", "in(bowl,fridge)"]
    out = []
    for i in range(n):
        facts = [spots[i % len(spots)]] + objs[: 1 + (i // len(spots)) % len(objs)]
        out.append(State.from_facts(facts))
    return out


def assert_no_key(caplog, *texts):
    for rec in caplog.records:
        assert KEY not in rec.getMessage(), rec.getMessage()
        assert KEY not in (rec.exc_text or "")
    for t in texts:
        assert KEY not in t


def exception_text(err: BaseException) -> str:
    return "".join(traceback.format_exception(err)) + repr(err) + str(vars(err))


# -- the HTTP client: one kind per failure, never another exception ------------------------------


@pytest.mark.parametrize("mode", sorted(HTTP_KINDS))
def test_every_transport_failure_is_a_typed_http_error(fault_server, redirect_target, caplog, mode):
    caplog.set_level(logging.DEBUG)
    fault_server.mode = mode
    fault_server.redirect_to = redirect_target.url + f"/chat/completions?token={KEY}"
    c = HttpClient(fault_server.url, api_key_env=KEY_ENV, timeout=TIMEOUT, retries=2, backoff=0.05)
    t = time.monotonic()
    with pytest.raises(HttpError) as e:
        c.post_json("chat/completions", {"model": "m", "messages": []})
    took = time.monotonic() - t
    assert e.value.kind == HTTP_KINDS[mode], str(e.value)
    assert isinstance(e.value, BackendError)
    assert took < BOUND, took
    assert_no_key(caplog, exception_text(e.value), repr(c))


def test_a_trickling_server_fails_after_about_timeout_not_timeout_per_read(fault_server):
    """A byte every 0.3 s keeps every read under a per-read timeout of 1 s; the deadline is for
    the whole call."""
    fault_server.mode = "trickle_body"
    c = HttpClient(fault_server.url, timeout=1.0, retries=3, backoff=0.0)
    t = time.monotonic()
    with pytest.raises(HttpError, match="within 1.0s") as e:
        c.post_json("x", {})
    took = time.monotonic() - t
    assert e.value.kind == "timeout" and 0.9 < took < 3.0, took
    assert fault_server.hits == 1  # a timeout has used the deadline: no retry


def test_a_huge_body_fails_fast_without_being_read(fault_server):
    fault_server.mode = "huge"
    c = HttpClient(fault_server.url, timeout=TIMEOUT, retries=0)
    t = time.monotonic()
    with pytest.raises(HttpError, match="300000000 bytes") as e:
        c.post_json("x", {})
    assert e.value.kind == "too_large" and time.monotonic() - t < 1.5
    fault_server.mode = "huge_chunked"  # no Content-Length: stops once past the cap
    small = HttpClient(fault_server.url, timeout=TIMEOUT, retries=0, max_body_bytes=1 << 20)
    with pytest.raises(HttpError, match="longer than 1048576") as e:
        small.post_json("x", {})
    assert e.value.kind == "too_large"


def test_redirects_are_not_followed_and_carry_nothing(fault_server, redirect_target):
    fault_server.mode = "redirect"
    fault_server.redirect_to = redirect_target.url + f"/chat/completions?key={KEY}"
    c = HttpClient(fault_server.url, api_key_env=KEY_ENV, timeout=TIMEOUT, retries=3, backoff=0.0)
    with pytest.raises(HttpError) as e:
        c.post_json("chat/completions", {})
    msg = str(e.value)
    assert e.value.kind == "redirect" and e.value.status == 302
    assert redirect_target.url in msg and KEY not in msg and "***" in msg
    assert fault_server.hits == 1  # not retried
    assert redirect_target.hits == 0  # the key went nowhere else


def test_retry_after_beyond_the_deadline_fails_at_once(fault_server):
    fault_server.mode = "429_long"
    slept = []
    c = HttpClient(fault_server.url, timeout=30.0, retries=5, max_retry_after=7200, sleep=slept.append)
    t = time.monotonic()
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    assert e.value.kind == "http_429" and e.value.retry_after == 3600
    assert slept == [] and fault_server.hits == 1 and time.monotonic() - t < 1.5


def test_retries_and_backoff_share_the_calls_deadline(fault_server):
    """Backoff that would run past the deadline is not slept: the last error comes at once."""
    fault_server.mode = "close"
    c = HttpClient(fault_server.url, timeout=1.0, retries=10, backoff=0.3, max_backoff=8.0)
    t = time.monotonic()
    with pytest.raises(HttpError) as e:
        c.post_json("x", {})
    took = time.monotonic() - t
    assert e.value.kind == "connection" and took < 1.5, took
    # 0.3 + 0.6 sleeps fit in 1 s, the 1.2 s one does not: three attempts
    assert 2 <= fault_server.hits <= 3 and c.stats["attempts"] == fault_server.hits


# -- the openai prior -------------------------------------------------------------------------


@pytest.mark.parametrize("mode", sorted(PRIOR_REASONS))
def test_prior_faults_end_in_counted_fallback(fault_server, redirect_target, caplog, mode, state, task):
    caplog.set_level(logging.DEBUG)
    fault_server.mode = mode
    fault_server.redirect_to = redirect_target.url + "/chat/completions"
    p = make_prior("openai", **endpoint(fault_server))
    t = time.monotonic()
    probs, u = p.distribution(Observation(state), task, FEW)
    took = time.monotonic() - t
    assert took < BOUND, took
    assert np.allclose(probs, 1 / len(FEW)) and u == pytest.approx(np.log(len(FEW)))
    use = p.usage()
    reason = PRIOR_REASONS[mode]
    assert use["fallbacks"] == 1 and use["fallback_reasons"] == {reason: 1}, use
    assert use["calls"] == 1 and use["backend_calls"] == 1 and use["cache_hits"] == 0
    json.dumps(use)
    assert redirect_target.hits == 0
    assert_no_key(caplog, repr(p), json.dumps(p.info()), json.dumps(use), str(p.stats))


@pytest.mark.parametrize("mode", ["hang", "500_echo", "cut", "garbage", "redirect"])
def test_strict_prior_raises_a_fallback_error_without_the_key(fault_server, redirect_target, caplog, mode,
                                                              state, task):
    caplog.set_level(logging.DEBUG)
    fault_server.mode = mode
    fault_server.redirect_to = redirect_target.url + f"/x?k={KEY}"
    p = make_prior("openai", **endpoint(fault_server, strict=True))
    with pytest.raises(BackendFallbackError) as e:
        p.distribution(state, task, FEW)
    assert e.value.reason == PRIOR_REASONS[mode] and isinstance(e.value, BackendError)
    assert p.usage()["fallback_reasons"] == {PRIOR_REASONS[mode]: 1}
    assert_no_key(caplog, exception_text(e.value))


def test_a_hung_prior_costs_one_timeout_per_decision(fault_server, state, make_task):
    """One decision asks the prior once a node; after the first timeout the breaker is open."""
    fault_server.mode = "hang"
    p = make_prior("openai", **endpoint(fault_server, timeout=1.0))
    t = time.monotonic()
    for i, s in enumerate(states(24)):
        p.distribution(s, make_task(f"task {i % 3}"), FEW)
    took = time.monotonic() - t
    assert took < 1.0 + 1.5, took  # one timeout, not 24 (nor 24 x the attempts)
    assert fault_server.hits == 1
    use = p.usage()
    assert use["fallback_reasons"] == {"timeout": 1, "circuit_open": 23}, use
    assert use["breaker_opens"] == 1 and 0 < use["breaker_open_s"] <= took


def test_half_open_one_probe_decides(fault_server, state, make_task):
    fault_server.mode = "hang"
    p = make_prior("openai", **endpoint(fault_server, timeout=0.5, cooldown_s=0.4))
    p.distribution(state, make_task("a"), FEW)  # timeout: open
    assert fault_server.hits == 1 and p.breaker.state == "open"
    p.distribution(state, make_task("b"), FEW)  # open: not asked
    assert fault_server.hits == 1
    time.sleep(0.45)
    assert p.breaker.state == "half-open"
    t = time.monotonic()
    p.distribution(state, make_task("c"), FEW)  # the probe: fails, reopens at once
    assert fault_server.hits == 2 and time.monotonic() - t < 1.5
    p.distribution(state, make_task("d"), FEW)
    assert fault_server.hits == 2 and p.breaker.state == "open"  # no second probe
    fault_server.mode = "ok"
    fault_server.ok_body = {"choices": [{"index": 0, "message": {"content": "C"}, "logprobs": {"content": [
        {"token": "C", "logprob": -0.1, "top_logprobs": [{"token": "C", "logprob": -0.1}]}]}}]}
    time.sleep(0.85)  # the cooldown doubled after the failed probe: 0.8 s
    probs, _ = p.distribution(state, make_task("e"), FEW)  # the probe succeeds: closed
    assert fault_server.hits == 3 and probs.argmax() == 2 and p.breaker.state == "closed"
    p.distribution(state, make_task("f"), FEW)
    assert fault_server.hits == 4
    use = p.usage()
    assert use["fallback_reasons"] == {"timeout": 2, "circuit_open": 2} and use["breaker_opens"] == 2
    assert 1.1 <= use["breaker_open_s"] <= 1.3  # 0.4 s, then 0.8 s


def test_non_transport_failures_still_need_max_failures_in_a_row(fault_server, state, make_task):
    fault_server.mode = "garbage"
    p = make_prior("openai", **endpoint(fault_server, max_failures=3))
    for i in range(5):
        p.distribution(state, make_task(f"t{i}"), FEW)
    assert fault_server.hits == 3
    assert p.usage()["fallback_reasons"] == {"bad_json": 3, "circuit_open": 2}


# -- the openai scorer ------------------------------------------------------------------------


@pytest.mark.parametrize("mode", sorted(SCORER_REASONS))
def test_scorer_faults_end_in_counted_fallback(fault_server, redirect_target, caplog, mode, task):
    caplog.set_level(logging.DEBUG)
    fault_server.mode = mode
    fault_server.redirect_to = redirect_target.url + "/chat/completions"
    s = make_scorer("openai", **endpoint(fault_server, samples=2, max_workers=4))
    obs = [Observation(x) for x in states(6)]
    t = time.monotonic()
    phi, u = s.score(obs, task)
    took = time.monotonic() - t
    assert took < BOUND, took
    assert np.all(phi == 0.5) and np.all(u == 0.25)
    use = s.usage()
    reason = SCORER_REASONS[mode]
    assert use["fallbacks"] == 6 and use["fallback_reasons"].get(reason, 0) >= 1, use
    assert set(use["fallback_reasons"]) <= {reason, "circuit_open"}, use
    assert use["calls"] == 6 and use["backend_calls"] == 1
    assert redirect_target.hits == 0
    assert_no_key(caplog, repr(s), json.dumps(s.info()), json.dumps(use), str(s.stats))


def test_a_hung_scorer_costs_one_timeout_per_decision(fault_server, task):
    """Batches of 8 observations, 4 in flight: the first batch waits one timeout (in parallel),
    sends no more once one timed out, and the breaker answers the later batches."""
    fault_server.mode = "hang"
    s = make_scorer("openai", **endpoint(fault_server, timeout=1.0, samples=3, supports_n=False, max_workers=4))
    batches = [[Observation(x) for x in states(24)[i:i + 8]] for i in range(0, 24, 8)]
    t = time.monotonic()
    for b in batches:
        s.score(b, task)
    took = time.monotonic() - t
    assert took < 1.0 + 1.5, took
    assert fault_server.hits <= 4  # the observations in flight; none after
    use = s.usage()
    assert use["fallbacks"] == 24 and use["fallback_reasons"]["timeout"] == fault_server.hits
    assert use["backend_calls"] == 1  # the later batches never reached the backend


def test_a_half_open_scorer_probes_with_one_observation(fault_server, task):
    fault_server.mode = "hang"
    s = make_scorer("openai", **endpoint(fault_server, timeout=0.5, cooldown_s=0.3, samples=1, max_workers=4))
    obs = [Observation(x) for x in states(8)]
    s.score(obs[:4], task)
    assert fault_server.hits == 4  # in flight together
    time.sleep(0.35)
    t = time.monotonic()
    s.score(obs[4:], task)
    assert fault_server.hits == 5 and time.monotonic() - t < 1.5  # the probe alone, then reopened
    assert s.breaker.state == "open"
    fault_server.mode = "ok"
    fault_server.ok_body = {"choices": [{"index": 0, "message": {"content": '{"progress": 0.4}'}}]}
    time.sleep(0.65)
    phi, _ = s.score(obs[4:], task)
    assert np.allclose(phi, 0.4) and fault_server.hits == 9 and s.breaker.state == "closed"


def test_scorer_seed_loop_shares_one_deadline(fault_server, task):
    """samples=5 without n: five requests, one deadline: a trickling server costs one timeout."""
    fault_server.mode = "trickle_body"
    s = make_scorer("openai", **endpoint(fault_server, timeout=1.0, samples=5, supports_n=False))
    t = time.monotonic()
    s.score([Observation(states(1)[0])], task)
    assert time.monotonic() - t < 2.5
    assert s.usage()["fallback_reasons"] == {"timeout": 1}


# -- secrets and option values ------------------------------------------------------------------


@pytest.mark.parametrize("options", [
    {"extra_params": {"api_key": KEY}},
    {"extra_params": {"headers": {"Authorization": f"Bearer {KEY}"}}},
    {"extra_params": {"user": KEY}},
    {"api_key": KEY},
    {"token": "abc"},
    {"extra_params": {"nested": [{"password": "hunter2"}]}},
])
def test_secrets_in_options_are_refused_before_any_request(fault_server, options):
    for make in (make_prior, make_scorer):
        with pytest.raises(ConfigError, match="api_key_env") as e:
            make("openai", **endpoint(fault_server), **options)
        assert KEY not in str(e.value) and "hunter2" not in str(e.value)
    assert fault_server.hits == 0


def test_a_key_given_as_api_key_env_is_not_echoed(fault_server):
    opts = {**endpoint(fault_server), "api_key_env": KEY}
    with pytest.raises(ConfigError, match="api_key_env") as e:
        make_prior("openai", **opts)
    assert KEY not in str(e.value)


def test_counts_named_tokens_are_not_secrets(fault_server):
    s = make_scorer("openai", **endpoint(fault_server, max_tokens=16))
    p = make_prior("openai", **endpoint(fault_server, answer_tokens=2, max_answer_tokens=8))
    assert s.max_tokens == 16 and p.answer_tokens == 2


# -- the CLI, in process ------------------------------------------------------------------------


def _plan(argv, capsys, tmp_path, monkeypatch):
    from uamcts.cli import main

    monkeypatch.chdir(tmp_path)
    saved = os.environ.copy()  # main() sets thread variables: give them back
    t = time.monotonic()
    try:
        code = main(argv)
    finally:
        os.environ.clear()
        os.environ.update(saved)
    took = time.monotonic() - t
    out, err = capsys.readouterr()
    return code, out, err, took


def _no_key_in_files(root):
    for p in root.rglob("*"):
        if p.is_file():
            assert KEY.encode() not in p.read_bytes(), p


def test_cli_plan_with_a_prior_whose_server_cuts_answers_short(fault_server, capsys, caplog, tmp_path,
                                                               monkeypatch):
    """An answer cut short (IncompleteRead) used to crash `uamcts plan`."""
    caplog.set_level(logging.DEBUG)
    fault_server.mode = "cut"
    opts = endpoint(fault_server, timeout=1.0, retries=1)
    code, out, err, took = _plan(["plan", "--task", "T1", "--world", "symbolic", "--seed", "0", "--method",
                                  "wm+llm", "--prior", "openai", "--prior-options", json.dumps(opts),
                                  "--simulations", "4", "--json", "--out", str(tmp_path / "trace.jsonl")],
                                 capsys, tmp_path, monkeypatch)
    assert code == 0, err
    assert took < 60, took
    json.loads(out)
    assert 1 <= fault_server.hits <= 2 * 2  # one failed question (two attempts), then the breaker
    assert_no_key(caplog, out, err)
    _no_key_in_files(tmp_path)


def test_cli_plan_with_a_scorer_whose_server_hangs(fault_server, capsys, caplog, tmp_path, monkeypatch):
    caplog.set_level(logging.DEBUG)
    fault_server.mode = "hang"
    # vision off: in the symbolic world a vision scorer has frames rendered for it (seconds each
    # on a loaded runner), which has nothing to do with the endpoint
    opts = endpoint(fault_server, timeout=1.0, retries=1, samples=2, vision=False)
    code, out, err, took = _plan(["plan", "--task", "T1", "--world", "symbolic", "--seed", "0", "--method",
                                  "wm+vlm", "--scorer", "openai", "--scorer-options", json.dumps(opts),
                                  "--simulations", "4", "--json"], capsys, tmp_path, monkeypatch)
    assert code == 0, err
    assert took < 60, took
    json.loads(out)
    # one batch in flight, then the breaker (a probe of one observation per cooldown at most)
    assert 1 <= fault_server.hits <= 6
    assert_no_key(caplog, out, err)
    _no_key_in_files(tmp_path)
