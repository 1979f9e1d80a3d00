"""One base for every kind of model backend: action priors, progress scorers, goal grounders.

A backend answers questions about a state ("which action next?", "how far along is the task?",
"which goal does this text mean?"). Whatever answers them (a local network, an HTTP endpoint, a
llama.cpp server), every kind needs the same machinery, kept here once:

* **the call cache** (:class:`~uamcts.models.cache.CallCache`): answers by question key; only
  real answers are cached, never fallbacks;
* **the circuit breaker** (:class:`CircuitBreaker`): a backend that keeps failing is not asked
  for ``cooldown_s`` seconds; the calls in between get the fallback (reason ``circuit_open``);
* **counted fallbacks**: every failed question ends in the kind's documented fallback value,
  counted by reason (the ``kind`` of the :class:`~uamcts.errors.BackendError`, e.g. ``timeout``);
  with ``strict=True`` a fallback raises :class:`BackendFallbackError` instead (counted all the
  same);
* :meth:`ModelBackend.usage` (what results record about the calls), :meth:`ModelBackend.info`
  (what they record about the backend), :meth:`ModelBackend.close` and ``with``.

The breaker (closed -> open -> half-open -> closed):

* closed: a *transport* failure (:data:`TRANSPORT_KINDS`: the service is down, hung, cut the
  answer short, sent too much, answered 5xx or 429 after the retries) opens it at once
  (``max_transport_failures=1``): a dead or hung service costs one ``timeout``, then nothing;
  any other failure (garbage, refusal, no label, ...) opens it after ``max_failures=3`` in a row;
* open: for ``cooldown_s`` (30 s); every call meanwhile is a ``circuit_open`` fallback;
* half-open: after the cooldown ONE call is let through as a probe and decides: success closes
  the breaker, failure of any kind reopens it at once with the cooldown doubled (up to
  ``max_cooldown_s``, 600 s), so a service that stays dead costs one probe per cooldown, fewer
  and fewer. ``max_failures=0`` switches the breaker off.

So a service that is dead or hung costs a backend at most one ``timeout`` (the HTTP client's
bound on a whole question, retries included: :mod:`uamcts.models.http`) per ``cooldown_s``
window: a planner decision shorter than ``cooldown_s`` pays at most one ``timeout`` per backend,
however many times it asks.

How a kind uses it (a goal grounder, text -> goal + confidence)::

    class GoalGrounder(ModelBackend):
        kind = "goal grounder"

        def ground(self, instruction, observation):
            obs = as_observation(observation)
            key = call_key(observation_key(obs), instruction, (), self._cache_extra())
            return self._guarded(
                key,
                compute=lambda: self._ground(obs, instruction),   # may raise BackendError
                fallback=lambda reason, err: (EMPTY_GOAL, 0.0),   # the documented fallback
                validate=self._checked,                          # raw -> value, or BackendError
            )

``_guarded`` counts the call, answers from the cache, consults the breaker, calls ``compute``,
passes its result through ``validate`` (a BackendError there is a failure like any other),
records success or failure with the breaker, caches the validated value and returns it; on any
failure it returns ``fallback(reason, error)`` (or raises in strict mode). A batched kind (the
scorers) uses :meth:`ModelBackend._guarded_batch`, which does the same per question and invokes
the backend once for all the questions not in the cache.

A kind declares the ranges of its numeric options in ``NUMBER_OPTIONS`` (merged along the
class hierarchy): :func:`~uamcts.models.options.check_options` refuses a value out of range before
anything is built (``{"cache_size": -1}`` on the command line is one line and exit code 2).

The bookkeeping lives in ``self.stats`` (``calls``, ``cache_hits``, ``backend_calls``,
``fallbacks``, ``fallback_reasons``), a plain dict subclasses add their own counters to.
"""

from __future__ import annotations

import logging
import math
import numbers
import threading
import time
from abc import ABC
from collections.abc import Callable, Sequence
from typing import Any

from uamcts.errors import BackendError, ConfigError
from uamcts.models.cache import CallCache

log = logging.getLogger(__name__)

#: failure kinds that mean the service itself is unusable right now (down, hung, cut short,
#: flooding, overloaded): one opens the breaker (``max_transport_failures``)
TRANSPORT_KINDS = frozenset({"connection", "timeout", "incomplete", "too_large", "protocol",
                             "http_5xx", "http_429"})

#: the reason of a call answered by the fallback because the breaker was open
CIRCUIT_OPEN = "circuit_open"

#: the reason of a failure whose error carries no kind (e.g. an answer of the wrong shape)
MALFORMED = "malformed"


class BackendFallbackError(BackendError):
    """A backend in strict mode fell back; ``reason`` is the fallback's counted reason."""

    def __init__(self, reason: str, message: str):
        self.reason = reason
        self.kind = reason
        super().__init__(message)


def failure_kind(err: BaseException) -> str:
    """The counted reason of a failure: the error's ``kind``, else ``malformed``."""
    return getattr(err, "kind", None) or MALFORMED


class CircuitBreaker:
    """Closed / open / half-open, see the module docstring. Thread-safe.

    ``allow()`` says whether a call may go to the backend now (half-open, it admits one probe at
    a time); ``success()`` / ``failure(kind)`` report an outcome; ``release()`` ends a probe that
    produced none. Outcomes reported while the breaker is open (calls that started before it
    opened) change nothing.
    """

    def __init__(self, max_failures: int = 3, cooldown_s: float = 30.0, clock: Callable[[], float] = time.monotonic,
                 *, max_transport_failures: int = 1, max_cooldown_s: float = 600.0):
        self.max_failures = int(max_failures)
        self.max_transport_failures = int(max_transport_failures)
        self.cooldown_s = float(cooldown_s)
        self.max_cooldown_s = max(float(max_cooldown_s), self.cooldown_s)
        self._clock = clock
        self._lock = threading.Lock()
        self.consecutive = 0  # failures in a row, of any kind
        self.transport_consecutive = 0  # transport failures in a row
        self.open_until = 0.0
        self.opened_at: float | None = None  # start of the open period; None while closed
        self.opens = 0
        self._cooldown = self.cooldown_s  # the present cooldown (doubled by each failed probe)
        self._probing = False
        self._probe_thread: int | None = None
        self._open_s_done = 0.0  # seconds open in the periods that ended

    @property
    def enabled(self) -> bool:
        return self.max_failures > 0

    # a period opened and its cooldown passed without a success since: the next call probes
    def _half_open(self, now: float) -> bool:
        return self.opened_at is not None and now >= self.open_until

    @property
    def is_open(self) -> bool:
        """Whether calls are refused now (within a cooldown)."""
        return self.enabled and self._clock() < self.open_until

    @property
    def state(self) -> str:
        now = self._clock()
        return "open" if now < self.open_until else "half-open" if self._half_open(now) else "closed"

    def allow(self) -> bool:
        if not self.enabled:
            return True
        with self._lock:
            now = self._clock()
            if now < self.open_until:
                return False
            if self._half_open(now):
                if self._probing:
                    return False  # one probe decides; the others fall back meanwhile
                self._probing = True
                self._probe_thread = threading.get_ident()
            return True

    def success(self) -> None:
        with self._lock:
            now = self._clock()
            if now < self.open_until:
                return
            if self._half_open(now):  # the probe succeeded: closed again
                self._open_s_done += self.open_until - self.opened_at
                self.opened_at = None
                self._cooldown = self.cooldown_s
            self.consecutive = 0
            self.transport_consecutive = 0
            self._probing = False

    def failure(self, kind: str = MALFORMED) -> None:
        if not self.enabled:
            return
        with self._lock:
            now = self._clock()
            if now < self.open_until:
                return
            self._probing = False
            if self._half_open(now):  # the probe failed: open again at once, for longer
                self._open_s_done += self.open_until - self.opened_at
                self._cooldown = min(self.max_cooldown_s, 2.0 * self._cooldown)
                self._open(now)
                return
            self.consecutive += 1
            transport = kind in TRANSPORT_KINDS
            self.transport_consecutive = self.transport_consecutive + 1 if transport else 0
            if self.consecutive >= self.max_failures or (
                    transport and 0 < self.max_transport_failures <= self.transport_consecutive):
                self._open(now)

    @property
    def probing(self) -> bool:
        """Whether this thread's call is the half-open breaker's probe."""
        with self._lock:
            return self._probing and self._probe_thread == threading.get_ident()

    def release(self) -> None:
        """End this thread's probe if it is still in flight (it produced no outcome)."""
        with self._lock:
            if self._probing and self._probe_thread == threading.get_ident():
                self._probing = False

    def trips_on(self, kind: str) -> bool:
        """Whether one more failure of ``kind`` opens the breaker (a batch stops early then)."""
        if not self.enabled:
            return False
        with self._lock:
            now = self._clock()
            if now < self.open_until or self._half_open(now):
                return True
            return kind in TRANSPORT_KINDS and 0 < self.max_transport_failures <= self.transport_consecutive + 1

    def _open(self, now: float) -> None:
        self.opened_at = now
        self.open_until = now + self._cooldown
        self.opens += 1
        self.consecutive = 0
        self.transport_consecutive = 0

    def open_seconds(self) -> float:
        """Wall seconds spent open: each period from its opening to the end of its cooldown, or to
        now while it lasts (the half-open wait for a probe is not counted)."""
        with self._lock:
            total = self._open_s_done
            if self.opened_at is not None:
                total += max(0.0, min(self.open_until, self._clock()) - self.opened_at)
            return total

    def __repr__(self) -> str:
        return (f"CircuitBreaker({self.state}, max_failures={self.max_failures}, "
                f"max_transport_failures={self.max_transport_failures}, cooldown_s={self.cooldown_s})")


def check_number(name: str, value: Any, integer: bool = False, low: float = 0.0,
                 high: float = math.inf) -> None:
    """``value`` a finite number in [low, high] (an integer where ``integer``), or one ConfigError
    naming the option, the value and what is valid."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    if ok and integer:
        ok = isinstance(value, numbers.Integral)
    if ok:
        ok = math.isfinite(value) and low <= value <= high
    if not ok:
        what = "an integer" if integer else "a finite number"
        where = f">= {low:g}" if high == math.inf else f"in [{low:g}, {high:g}]"
        raise ConfigError(f"option {name!r} must be {what} {where}, got {value!r}")


class ModelBackend(ABC):
    """Base of every model backend; see the module docstring.

    ``cache_size`` answers are kept (0: none); ``max_failures`` / ``max_transport_failures`` /
    ``cooldown_s`` / ``max_cooldown_s`` set the circuit breaker; ``strict=True`` raises
    :class:`BackendFallbackError` where the backend would fall back.
    """

    #: the kind of model, in messages ("prior", "scorer", "goal grounder")
    kind: str = "backend"
    #: registry name
    name: str = "base"
    #: True where the backend reads simulator truth a real robot does not have
    privileged: bool = False
    #: whether the backend reads the observation's RGB frame
    accepts_images: bool = False

    #: numeric options and their valid ranges, (integer, low, high); a subclass adds its own
    #: (merged along the MRO): checked by :func:`~uamcts.models.options.check_options` before a
    #: backend is built, and by the constructors themselves
    NUMBER_OPTIONS: dict[str, tuple[bool, float, float]] = {
        "cache_size": (True, 0, math.inf),
        "max_failures": (True, 0, math.inf),
        "max_transport_failures": (True, 0, math.inf),
        "cooldown_s": (False, 0.0, math.inf),
        "max_cooldown_s": (False, 0.0, math.inf),
    }

    @classmethod
    def check_option_values(cls, options: dict[str, Any]) -> None:
        """ConfigError for the first option in ``options`` out of its range (NUMBER_OPTIONS) or a
        non-boolean ``strict``; options not listed are left to the constructors."""
        bounds: dict[str, tuple[bool, float, float]] = {}
        for klass in reversed(cls.__mro__):
            bounds.update(klass.__dict__.get("NUMBER_OPTIONS", {}))
        for k, v in options.items():
            if k in bounds:
                check_number(k, v, *bounds[k])
        if "strict" in options and not isinstance(options["strict"], bool):
            raise ConfigError(f"option 'strict' must be true or false, got {options['strict']!r}")

    def __init__(
        self,
        *,
        cache_size: int = 4096,
        max_failures: int = 3,
        cooldown_s: float = 30.0,
        max_transport_failures: int = 1,
        max_cooldown_s: float = 600.0,
        strict: bool = False,
    ):
        self.check_option_values({"cache_size": cache_size, "max_failures": max_failures,
                                  "max_transport_failures": max_transport_failures, "cooldown_s": cooldown_s,
                                  "max_cooldown_s": max_cooldown_s, "strict": strict})
        self.strict = strict
        self.cache = CallCache(cache_size)
        self.breaker = CircuitBreaker(max_failures, cooldown_s, max_transport_failures=max_transport_failures,
                                      max_cooldown_s=max_cooldown_s)
        self._stats_lock = threading.Lock()
        self.stats: dict[str, Any] = {
            "calls": 0,
            "cache_hits": 0,
            "backend_calls": 0,
            "fallbacks": 0,
            "fallback_reasons": {},
        }

    # -- public ----------------------------------------------------------------------------------
    def usage(self) -> dict[str, Any]:
        """What the backend was asked since it was built (JSON-able; never a key or a text):

        ``calls``           questions asked (a scorer: one per observation)
        ``cache_hits``      of them answered from the cache
        ``backend_calls``   times the backend itself was invoked (a scorer's batch counts once)
        ``fallbacks``       questions answered by the fallback, ``fallback_reasons`` by reason
                            (``circuit_open``: asked while the breaker was open)
        ``breaker_open_s``  wall seconds the circuit breaker spent open (each open period from
                            its opening to the end of its cooldown, or to now)
        ``breaker_opens``   how many times it opened

        Counts are cumulative: :func:`usage_delta` gives those of one episode.
        """
        with self._stats_lock:
            return {
                "calls": int(self.stats["calls"]),
                "cache_hits": int(self.stats["cache_hits"]),
                "backend_calls": int(self.stats["backend_calls"]),
                "fallbacks": int(self.stats["fallbacks"]),
                "fallback_reasons": {k: int(v) for k, v in sorted(self.stats["fallback_reasons"].items())},
                "breaker_open_s": round(self.breaker.open_seconds(), 3),
                "breaker_opens": int(self.breaker.opens),
            }

    @property
    def available(self) -> bool:
        """False while the circuit breaker is open: a call would be answered by the fallback
        without reaching the backend (a caller may skip costly inputs, e.g. rendering a frame)."""
        return not self.breaker.is_open

    def info(self) -> dict[str, Any]:
        """What results record about this backend (never a key or a secret)."""
        return {"backend": self.name, "privileged": self.privileged, "accepts_images": self.accepts_images}

    def close(self) -> None:
        """Release processes or models; the base has none."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- for the kinds -----------------------------------------------------------------------------
    def _cache_extra(self) -> str:
        """Backend settings that change its answers (model, prompt, temperature, ...): part of
        every cache key."""
        return self.name

    def _guarded(
        self,
        key: str,
        compute: Callable[[], Any],
        fallback: Callable[[str, BaseException | None], Any],
        validate: Callable[[Any], Any] | None = None,
    ) -> Any:
        """One question through the cache, the breaker and the fallback; see the module doc."""
        return self._guarded_batch([key], lambda todo: [compute()], fallback, validate)[0]

    def _guarded_batch(
        self,
        keys: Sequence[str],
        compute: Callable[[list[int]], Sequence[Any]],
        fallback: Callable[[str, BaseException | None], Any],
        validate: Callable[[Any], Any] | None = None,
    ) -> list[Any]:
        """Questions ``keys`` at once: cached answers first, then ONE ``compute(todo)`` for the
        indices ``todo`` of the rest, returning one raw result or one BackendError per index (or
        raising a BackendError for all). Each raw result goes through ``validate``; each failure
        ends in ``fallback(reason, error)``. Errors that are not BackendErrors propagate (bugs,
        ConfigErrors)."""
        n = len(keys)
        out: list[Any] = [None] * n
        todo: list[int] = []
        with self._stats_lock:
            self.stats["calls"] += n
        for i, k in enumerate(keys):
            hit = self.cache.get(k)
            if hit is None:
                todo.append(i)
            else:
                with self._stats_lock:
                    self.stats["cache_hits"] += 1
                out[i] = hit
        if not todo:
            return out
        failed: list[tuple[str, BaseException | None]] = []
        if not self.breaker.allow():
            for i in todo:
                out[i] = self._fall_back(CIRCUIT_OPEN, None, fallback, failed)
            return self._strict_check(out, failed)
        try:
            with self._stats_lock:
                self.stats["backend_calls"] += 1
            try:
                results = list(compute(todo))
                if len(results) != len(todo):
                    raise BackendError(f"{self.name} {self.kind} returned {len(results)} results for {len(todo)}")
            except BackendError as e:
                results = [e] * len(todo)
            for i, r in zip(todo, results):
                if not isinstance(r, BaseException) and validate is not None:
                    try:
                        r = validate(r)
                    except BackendError as e:
                        r = e
                if isinstance(r, BaseException):
                    if not isinstance(r, BackendError):
                        raise r
                    reason = failure_kind(r)
                    if reason != CIRCUIT_OPEN:
                        self.breaker.failure(reason)
                    out[i] = self._fall_back(reason, r, fallback, failed)
                    continue
                self.breaker.success()
                self.cache.put(keys[i], r)
                out[i] = r
        finally:
            self.breaker.release()  # a probe that produced no outcome (e.g. a bug raised)
        return self._strict_check(out, failed)

    # -- internals ---------------------------------------------------------------------------------
    def _fall_back(self, reason: str, err: BaseException | None, fallback, failed: list) -> Any:
        with self._stats_lock:
            self.stats["fallbacks"] += 1
            reasons = self.stats["fallback_reasons"]
            reasons[reason] = reasons.get(reason, 0) + 1
        if err is not None and reason != CIRCUIT_OPEN:
            log.warning("%s %s fell back (%s): %s", self.name, self.kind, reason, err)
        failed.append((reason, err))
        return fallback(reason, err)

    def _strict_check(self, out: list[Any], failed: list[tuple[str, BaseException | None]]) -> list[Any]:
        if self.strict and failed:
            reason, err = failed[0]
            detail = f": {err}" if err is not None else " (the circuit breaker is open)"
            raise BackendFallbackError(
                reason, f"the {self.name} {self.kind} failed ({reason}) and is strict{detail}") from None
        return out


def usage_delta(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """``after - before`` of two :meth:`ModelBackend.usage` dicts (one episode's usage)."""
    out: dict[str, Any] = {}
    for k, v in after.items():
        if isinstance(v, dict) and all(isinstance(n, (int, float)) and not isinstance(n, bool)
                                       for n in v.values()):
            b = before.get(k) or {}
            d = {r: n - b.get(r, 0) for r, n in v.items() if n - b.get(r, 0)}
            out[k] = d
        elif isinstance(v, dict):  # a nested backend's own usage (a cascade's second grounder)
            out[k] = usage_delta(before.get(k) or {}, v)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            d = v - before.get(k, 0)
            out[k] = round(d, 3) if isinstance(d, float) else d
        else:
            out[k] = v
    return out


__all__ = ["BackendFallbackError", "CIRCUIT_OPEN", "CircuitBreaker", "ModelBackend", "TRANSPORT_KINDS",
           "failure_kind", "usage_delta"]
