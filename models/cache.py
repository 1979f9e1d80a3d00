"""A bounded, thread-safe cache for model calls, keyed by state, task text and action set.

The planner asks the prior and the progress scorer about the same node many times (transpositions,
replanning with subtree reuse); a language-model call costs milliseconds to seconds, so every
backend answers repeated questions from here. The key is a digest of

* the state's canonical key (the packed fact vector: poses are not part of it), or the
  observation's text when it has no state,
* the task instruction,
* the ordered action texts (for priors; empty for scorers),
* any backend-specific extra (model name, prompt version, mode).
"""

from __future__ import annotations

import hashlib
import numbers
import threading
from collections import OrderedDict
from collections.abc import Iterable
from typing import Any

from uamcts.errors import ConfigError


def call_key(state_key: bytes | str, task_text: str, actions: Iterable[str] = (), extra: str = "") -> str:
    """A stable hex digest for one question to a model."""
    h = hashlib.blake2b(digest_size=20)
    if isinstance(state_key, str):
        state_key = state_key.encode()
    for part in (state_key, task_text.encode(), "\x1f".join(actions).encode(), extra.encode()):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


class CallCache:
    """Least-recently-used cache of answers; ``maxsize=0`` disables it."""

    def __init__(self, maxsize: int = 4096):
        if isinstance(maxsize, bool) or not isinstance(maxsize, numbers.Integral) or maxsize < 0:
            raise ConfigError(f"cache_size must be an integer >= 0, got {maxsize!r}")
        self.maxsize = int(maxsize)
        self._data: OrderedDict[str, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: str) -> Any | None:
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                self.hits += 1
                return self._data[key]
            self.misses += 1
            return None

    def put(self, key: str, value: Any) -> None:
        if self.maxsize == 0:
            return
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key: str) -> bool:
        return key in self._data

    def __repr__(self) -> str:
        return f"CallCache(size={len(self)}, maxsize={self.maxsize}, hits={self.hits}, misses={self.misses})"
