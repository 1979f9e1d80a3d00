"""Progress from any OpenAI-compatible chat endpoint (GPT-4o, vLLM, Ollama, llama.cpp).

For each observation: the instruction, the scene description and (``vision=True``, the default)
the frame as a base64 PNG data URL; ``samples`` answers (``n`` in one request where
``supports_n``, else a seed loop) at ``temperature``. Each answer is parsed strictly as JSON
``{"progress": p}`` with ``0 <= p <= 1`` (code fences stripped), else by a regex fallback (a
``progress`` field, a percentage, or a lone number in [0, 1]); unparsable answers are counted
and dropped. phi is the mean of the parsed samples, u_vlm their variance (or the entropy of
their 11-bin histogram). The answer format is requested by the capability flag
``response_format``: ``"json_schema"`` (OpenAI structured outputs, vLLM, Ollama),
``"json_object"`` (JSON mode), ``"json_object+schema"`` (llama-cpp-python's server, which
rejects ``json_schema`` but constrains JSON mode to a schema by grammar) or ``"none"`` (prompt
only).

Observations of a batch are asked concurrently (``max_workers`` threads), each within one
``timeout`` (all its samples and retries together). Once an observation of the batch fails in a
way that opens the circuit breaker (a transport failure: the service is down or hung), no
further observation of that batch is sent (they fall back as ``circuit_open``): a batch against
a hung service costs one ``timeout`` (the observations in flight wait it out together), not one
per observation. The batch that probes a half-open breaker sends one observation first, and the
others only if it succeeded.
"""

from __future__ import annotations

import json
import math
import re
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.backend import CIRCUIT_OPEN, failure_kind
from uamcts.models.http import ChatClient, HttpError, choice_text, user_message
from uamcts.models.observation import Observation
from uamcts.models.options import refuse_secrets
from uamcts.models.scorers.base import ScorerBackend, histogram_entropy

RESPONSE_FORMATS = ("json_schema", "json_object", "json_object+schema", "none")

SYSTEM_PROMPT = (
    "You judge how much of a household task a robot has completed, from the camera image and "
    "the scene description. You answer with JSON only."
)

PROGRESS_SCHEMA = {
    "type": "object",
    "properties": {"progress": {"type": "number", "minimum": 0, "maximum": 1}},
    "required": ["progress"],
    "additionalProperties": False,
}

_FENCE = re.compile(r"^```(?:json)?\s*(.*?)\s*```$", re.S)
_FIELD = re.compile(r"progress\W{0,4}?\s*[:=]\s*\"?(-?\d+(?:\.\d+)?)\s*(%?)", re.I)
_PERCENT = re.compile(r"(-?\d+(?:\.\d+)?)\s*%")
_NUMBER = re.compile(r"(?<![\w.])(-?\d+(?:\.\d+)?)(?![\w.])")


def build_progress_prompt(instruction: str, description: str | None) -> str:
    lines = [f"Task: {instruction}"]
    if description:
        lines.append(f"Scene: {description}")
    lines.append(
        "How much of the task is complete? Answer with JSON {\"progress\": p}, where p is a number "
        "from 0 (nothing done) to 1 (task complete)."
    )
    return "\n".join(lines)


def parse_strict(text: str) -> float | None:
    """``{"progress": p}`` with p a number in [0, 1], nothing else accepted."""
    s = text.strip()
    m = _FENCE.match(s)
    if m:
        s = m.group(1)
    try:
        obj = json.loads(s)
    except ValueError:
        return None
    if not isinstance(obj, dict):
        return None
    v = obj.get("progress")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    v = float(v)
    return v if np.isfinite(v) and 0.0 <= v <= 1.0 else None


def parse_lenient(text: str) -> float | None:
    """The regex fallback: a ``progress`` field, a percentage, or a lone number in [0, 1].

    A whole number in (1, 100] in the field is read as a percentage; other values outside
    [0, 1] (such as 1.38) are rejected, not clipped.
    """
    m = _FIELD.search(text)
    if m:
        v = float(m.group(1))
        if m.group(2) or (1.0 < v <= 100.0 and v.is_integer()):  # "40" or "40%": a percentage
            v /= 100.0
        return v if 0.0 <= v <= 1.0 else None
    m = _PERCENT.search(text)
    if m:
        v = float(m.group(1)) / 100.0
        return v if 0.0 <= v <= 1.0 else None
    nums = [float(x) for x in _NUMBER.findall(text)]
    inside = [v for v in nums if 0.0 <= v <= 1.0]
    return inside[0] if len(inside) == 1 else None


class OpenAIScorer(ScorerBackend):
    name = "openai"
    NUMBER_OPTIONS = {"timeout": (False, 0.001, math.inf), "retries": (True, 0, 100),
                      "backoff": (False, 0.0, 3600.0), "samples": (True, 1, math.inf),
                      "max_workers": (True, 1, 64), "temperature": (False, 0.0, math.inf),
                      "max_tokens": (True, 1, math.inf)}

    def __init__(
        self,
        *,
        base_url: str | None = None,
        model: str | None = None,
        api_key_env: str | None = None,
        samples: int = 5,
        temperature: float = 1.0,
        supports_n: bool = True,
        response_format: str = "json_schema",
        vision: bool = True,
        send_description: bool = True,
        max_tokens: int = 48,
        seed: int = 0,
        max_workers: int = 4,
        system_prompt: str = SYSTEM_PROMPT,
        extra_params: dict[str, Any] | None = None,
        timeout: float = 60.0,
        retries: int = 3,
        backoff: float = 0.5,
        **kw: Any,
    ):
        super().__init__(**kw)
        if not base_url:
            raise ConfigError("the openai scorer needs base_url (no endpoint is contacted by default)")
        if response_format not in RESPONSE_FORMATS:
            raise UnknownNameError("response format", response_format, RESPONSE_FORMATS)
        if samples < 1 or max_workers < 1:
            raise ConfigError("samples and max_workers must be >= 1")
        refuse_secrets("extra_params", extra_params)
        self.chat = ChatClient(
            base_url, model or "", api_key_env=api_key_env, timeout=timeout, retries=retries, backoff=backoff
        )
        self.samples = int(samples)
        self.temperature = float(temperature)
        self.supports_n = bool(supports_n)
        self.response_format = response_format
        self.vision = bool(vision)
        self.accepts_images = self.vision
        self.send_description = bool(send_description)
        self.max_tokens = int(max_tokens)
        self.seed = int(seed)
        self.max_workers = int(max_workers)
        self.system_prompt = system_prompt
        self.extra_params = dict(extra_params or {})
        self.stats.update({"images_sent": 0, "parsed_strict": 0, "parsed_regex": 0, "unparsed": 0, "refusals": 0})

    def __repr__(self) -> str:
        return f"OpenAIScorer(samples={self.samples}, chat={self.chat!r})"

    def messages(self, obs: Observation, instruction: str) -> list[dict[str, Any]]:
        desc = obs.description if self.send_description else None
        rgb = obs.rgb if self.vision else None
        if rgb is not None:
            self.stats["images_sent"] += 1
        return [
            {"role": "system", "content": self.system_prompt},
            user_message(build_progress_prompt(instruction, desc), rgb),
        ]

    def _params(self) -> dict[str, Any]:
        p: dict[str, Any] = {"temperature": self.temperature, "max_tokens": self.max_tokens}
        if self.response_format == "json_schema":
            p["response_format"] = {
                "type": "json_schema",
                "json_schema": {"name": "progress", "strict": True, "schema": PROGRESS_SCHEMA},
            }
        elif self.response_format == "json_object":
            p["response_format"] = {"type": "json_object"}
        elif self.response_format == "json_object+schema":  # llama-cpp-python's grammar-backed form
            p["response_format"] = {"type": "json_object", "schema": PROGRESS_SCHEMA}
        return {**p, **self.extra_params}

    def parse(self, text: str) -> float | None:
        v = parse_strict(text)
        if v is not None:
            self.stats["parsed_strict"] += 1
            return v
        v = parse_lenient(text)
        if v is not None:
            self.stats["parsed_regex"] += 1
            return v
        self.stats["unparsed"] += 1
        return None

    def score_one(self, obs: Observation, instruction: str) -> tuple[float, float]:
        choices = self.chat.samples(
            self.messages(obs, instruction), self.samples, supports_n=self.supports_n, seed=self.seed,
            **self._params(),
        )
        values = []
        for c in choices:
            try:
                v = self.parse(choice_text(c))
            except HttpError as e:
                if e.kind == "refusal":
                    self.stats["refusals"] += 1
                    continue
                raise
            if v is not None:
                values.append(v)
        if not values:
            raise HttpError("unparsed", f"none of {len(choices)} answers held a progress value")
        arr = np.asarray(values)
        u = float(arr.var()) if self.uncertainty == "variance" else histogram_entropy(arr)
        return float(arr.mean()), u

    def _one(self, obs: Observation, instruction: str) -> tuple[float, float] | BackendError:
        try:
            return self.score_one(obs, instruction)
        except BackendError as e:
            return e
        except (KeyError, TypeError, AttributeError, IndexError, ValueError) as e:
            return HttpError("malformed", f"malformed answer: {type(e).__name__}: {e}")

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        stop = threading.Event()  # set by a failure that opens the breaker: ask no more

        def one(o: Observation):
            if stop.is_set():
                return HttpError(CIRCUIT_OPEN, "not asked: an earlier observation of this batch failed")
            r = self._one(o, instruction)
            if isinstance(r, BackendError) and self.breaker.trips_on(failure_kind(r)):
                stop.set()
            return r

        if len(observations) == 1 or self.max_workers == 1:
            return [one(o) for o in observations]
        first: list = []
        if self.breaker.probing:  # half-open: one observation alone decides, then the others
            first = [one(observations[0])]
            observations = observations[1:]
        with ThreadPoolExecutor(min(self.max_workers, len(observations))) as pool:
            return first + list(pool.map(one, observations))

    def _cache_extra(self) -> str:
        return "|".join(map(str, (self.name, self.chat.model, self.samples, self.temperature, self.vision,
                                  self.send_description, self.uncertainty, self.system_prompt)))

    def info(self) -> dict[str, Any]:
        return {**super().info(), "model": self.chat.model, "endpoint": self.chat.http.base_url,
                "samples": self.samples, "temperature": self.temperature,
                "response_format": self.response_format, "http": dict(self.chat.http.stats)}
