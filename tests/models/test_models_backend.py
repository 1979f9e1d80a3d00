"""The shared base of every model backend: guarded calls, the breaker, usage(), strict."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from uamcts.errors import BackendError, ConfigError
from uamcts.models import Observation, make_prior, make_scorer
from uamcts.models.backend import BackendFallbackError, CircuitBreaker, ModelBackend, usage_delta
from uamcts.models.cache import call_key
from uamcts.models.http import HttpError
from uamcts.models.priors import PriorBackend
from uamcts.models.scorers import ScorerBackend

USAGE_KEYS = {"calls", "cache_hits", "backend_calls", "fallbacks", "fallback_reasons", "breaker_open_s",
              "breaker_opens"}


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def err(kind):
    e = BackendError(kind)
    e.kind = kind
    return e


class EchoGrounder(ModelBackend):
    """A third kind, as the module docstring shows one: text -> (goal, confidence)."""

    kind = "goal grounder"
    name = "echo"

    def __init__(self, answers, **kw):
        super().__init__(**kw)
        self.answers = list(answers)

    def ground(self, text):
        key = call_key("", text, (), self._cache_extra())
        return self._guarded(key, compute=lambda: self._ground(text), fallback=lambda reason, e: (None, 0.0),
                             validate=self._checked)

    def _ground(self, text):
        a = self.answers.pop(0)
        if isinstance(a, BaseException):
            raise a
        return a

    def _checked(self, raw):
        goal, conf = raw
        if not 0.0 <= conf <= 1.0:
            raise err("bad_confidence")
        return goal, float(conf)


def test_a_new_kind_gets_cache_fallbacks_and_usage():
    g = EchoGrounder([("mug in sink", 0.9), err("timeout"), ("x", 7.0), ("cup in fridge", 0.8)],
                     max_failures=5, max_transport_failures=0)
    assert g.ground("put the mug in the sink") == ("mug in sink", 0.9)
    assert g.ground("put the mug in the sink") == ("mug in sink", 0.9)  # cached
    assert g.ground("a") == (None, 0.0)  # the call failed: fallback, not cached
    assert g.ground("b") == (None, 0.0)  # validate refused the answer
    assert g.ground("b") == ("cup in fridge", 0.8)
    use = g.usage()
    assert set(use) == USAGE_KEYS and json.loads(json.dumps(use)) == use
    assert use == {"calls": 5, "cache_hits": 1, "backend_calls": 4, "fallbacks": 2,
                   "fallback_reasons": {"bad_confidence": 1, "timeout": 1}, "breaker_open_s": 0.0,
                   "breaker_opens": 0}
    assert g.info() == {"backend": "echo", "privileged": False, "accepts_images": False}


def test_strict_raises_the_counted_fallback():
    g = EchoGrounder([err("refusal"), err("timeout")], strict=True)
    with pytest.raises(BackendFallbackError) as e:
        g.ground("a")
    assert e.value.reason == "refusal" and "refusal" in str(e.value) and isinstance(e.value, BackendError)
    with pytest.raises(BackendFallbackError):
        g.ground("b")  # a transport failure: the breaker opens
    with pytest.raises(BackendFallbackError, match="circuit breaker is open") as e:
        g.ground("c")
    assert e.value.reason == "circuit_open"
    assert g.usage()["fallback_reasons"] == {"circuit_open": 1, "refusal": 1, "timeout": 1}


def test_bugs_are_not_swallowed():
    g = EchoGrounder([KeyError("bug")])
    with pytest.raises(KeyError):
        g.ground("a")
    assert not g.breaker._probing


def test_context_manager_closes():
    closed = []

    class K(EchoGrounder):
        def close(self):
            closed.append(1)

    with K([]) as k:
        assert isinstance(k, ModelBackend)
    assert closed == [1]


# -- the breaker ----------------------------------------------------------------------------------


def test_one_transport_failure_opens_other_failures_need_max_failures():
    c = Clock()
    b = CircuitBreaker(3, 30.0, c)
    for _ in range(2):
        assert b.allow()
        b.failure("bad_json")
    assert b.state == "closed"
    b.success()
    b.failure("bad_json")
    b.failure("unparsed")
    assert b.state == "closed"
    b.failure("timeout")  # transport: at once
    assert b.state == "open" and not b.allow() and b.opens == 1
    c.t += 29.9
    assert not b.allow()
    c.t += 0.2
    assert b.state == "half-open"


def test_half_open_admits_one_probe_and_it_decides():
    c = Clock()
    b = CircuitBreaker(3, 10.0, c, max_cooldown_s=35.0)
    b.failure("connection")
    c.t += 10.0
    assert b.allow() and b.probing
    assert not b.allow()  # a second caller while the probe is out falls back
    b.failure("bad_json")  # the probe failed (any kind): open at once, cooldown doubled
    assert b.state == "open" and b.open_until == pytest.approx(c.t + 20.0)
    c.t += 20.0
    assert b.allow()
    b.failure("timeout")
    assert b.open_until == pytest.approx(c.t + 35.0)  # doubled, capped at max_cooldown_s
    c.t += 35.0
    assert b.allow()
    b.success()
    assert b.state == "closed" and b.allow()
    assert b.open_seconds() == pytest.approx(10 + 20 + 35)
    b.failure("timeout")  # closed again: the cooldown is back to 10 s
    assert b.open_until == pytest.approx(c.t + 10.0)
    c.t += 4
    assert b.open_seconds() == pytest.approx(65 + 4)


def test_the_probe_is_one_threads_own():
    c = Clock()
    b = CircuitBreaker(3, 1.0, c)
    b.failure("timeout")
    c.t += 1.0
    assert b.allow()
    seen = []
    t = threading.Thread(target=lambda: (seen.append(b.probing), b.release()))
    t.start()
    t.join()
    assert seen == [False] and b.probing  # another thread neither owns nor ends it
    b.release()
    assert not b.probing and b.allow()


def test_max_failures_zero_switches_the_breaker_off():
    b = CircuitBreaker(0, 30.0)
    for _ in range(5):
        b.failure("timeout")
    assert b.allow() and not b.is_open and not b.trips_on("timeout")


def test_usage_delta_gives_one_episodes_usage():
    before = {"calls": 3, "cache_hits": 1, "backend_calls": 2, "fallbacks": 1,
              "fallback_reasons": {"timeout": 1}, "breaker_open_s": 1.5, "breaker_opens": 1}
    after = {"calls": 10, "cache_hits": 4, "backend_calls": 3, "fallbacks": 5,
             "fallback_reasons": {"timeout": 1, "circuit_open": 4}, "breaker_open_s": 4.0, "breaker_opens": 1}
    assert usage_delta(before, after) == {"calls": 7, "cache_hits": 3, "backend_calls": 1, "fallbacks": 4,
                                          "fallback_reasons": {"circuit_open": 4}, "breaker_open_s": 2.5,
                                          "breaker_opens": 0}


def test_usage_delta_reads_a_nested_backends_usage():
    # a cascade grounder reports its second grounder's usage inside its own
    before = {"calls": 2, "second_rejected": {"unnamed_object": 1},
              "second": {"calls": 1, "fallback_reasons": {}}}
    after = {"calls": 5, "second_rejected": {"unnamed_object": 1, "fewer_literals": 2},
             "second": {"calls": 3, "fallback_reasons": {"timeout": 1}}}
    assert usage_delta(before, after) == {"calls": 3, "second_rejected": {"fewer_literals": 2},
                                          "second": {"calls": 2, "fallback_reasons": {"timeout": 1}}}
    assert usage_delta({}, {"second": {"calls": 1}}) == {"second": {"calls": 1}}


# -- priors and scorers on the base ----------------------------------------------------------------


def test_priors_and_scorers_are_model_backends_with_the_old_stats(state, task):
    p = make_prior("uniform", cache_size=8)
    s = make_scorer("oracle")
    assert isinstance(p, PriorBackend) and isinstance(p, ModelBackend)
    assert isinstance(s, ScorerBackend) and isinstance(s, ModelBackend)
    acts = ["open the fridge", "close the fridge"]
    p.distribution(Observation(state), task, acts)
    p.distribution(Observation(state), task, acts)
    s.score([state, state], task)
    assert p.stats["calls"] == 2 and p.stats["cache_hits"] == 1 and p.stats["backend_calls"] == 1
    assert s.stats["observations"] == 2 and s.stats["calls"] == 2 and s.stats["backend_calls"] == 1
    assert p.usage()["calls"] == 2 and s.usage()["cache_hits"] == 0
    assert p.info()["mix"] == 0.0 and s.info()["label"] == "oracle (privileged)"


def test_scorer_strict_counts_every_observation_then_raises(task):
    from uamcts.domain.state import State

    class Half(ScorerBackend):
        name = "half"

        def _score_batch(self, observations, task, instruction):
            return [(0.3, 0.01), HttpError("unparsed", "nothing"), (0.7, 0.02)]

    obs = [State.from_facts([f"at({n})"]) for n in ("sink", "fridge", "stove")]
    s = Half(strict=True)
    with pytest.raises(BackendFallbackError) as e:
        s.score(obs, task)
    assert e.value.reason == "unparsed"
    assert s.usage()["fallback_reasons"] == {"unparsed": 1} and len(s.cache) == 2  # the good ones kept
    phi, _ = Half().score(obs, task)
    assert np.allclose(phi, [0.3, 0.5, 0.7])


def test_bad_strict_and_breaker_options():
    with pytest.raises(ConfigError, match="strict"):
        make_prior("uniform", strict=1)
    with pytest.raises(ConfigError, match="max_transport_failures"):
        make_prior("uniform", max_transport_failures=-1)
