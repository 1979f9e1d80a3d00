"""The prior from any OpenAI-compatible chat endpoint (OpenAI, vLLM, Ollama, llama.cpp).

Two modes:

``logprobs`` (default)
    The prompt lists the candidate actions under single-character labels (A-Z, a-z, 0-9) and
    asks for the letter. One request with ``max_tokens`` of a few tokens, ``logprobs`` and
    ``top_logprobs``; at the first answer position whose top alternatives contain a label, the
    label probabilities are read (token variants such as ``" A"`` or ``"A."`` are summed),
    labels missing from the top list get a floor (``floor``, or half the least likely listed
    alternative: a missing label is at most that likely), and the result is renormalised.

``sample``
    As in LLM-MCTS: ``samples`` answers at ``temperature`` (``n`` in one request where the
    server supports it, else a seed loop), each matched to an action by its text (exact, then
    containment), then by the nearest MiniLM embedding above ``min_similarity``; the counts are
    the distribution. Unmatched answers are counted in ``stats["unmatched"]``.

With ``vision=True`` the observation's frame goes with the scene description as a base64 PNG
data URL. Failures of every kind end in the base class's counted uniform fallback.
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UnknownNameError
from uamcts.models.http import ChatClient, HttpError, choice_text, user_message
from uamcts.models.observation import Observation
from uamcts.models.options import refuse_secrets
from uamcts.models.priors.base import SYSTEM_PROMPT, PriorBackend, build_prior_prompt, labels_for

_STRIP = " \t\n\r()[]{}.:,;*'\"`"


def _words(text: str) -> str:
    return " ".join(re.sub(r"[^a-z0-9 ]+", " ", text.lower()).split())


class OpenAIPrior(PriorBackend):
    name = "openai"
    NUMBER_OPTIONS = {"timeout": (False, 0.001, math.inf), "retries": (True, 0, 100),
                      "backoff": (False, 0.0, 3600.0), "top_logprobs": (True, 1, 20),
                      "answer_tokens": (True, 1, math.inf), "samples": (True, 1, math.inf),
                      "temperature": (False, 0.0, math.inf), "max_answer_tokens": (True, 1, math.inf)}

    def __init__(
        self,
        *,
        base_url: str | None = None,
        model: str | None = None,
        api_key_env: str | None = None,
        mode: str = "logprobs",
        top_logprobs: int = 20,
        answer_tokens: int = 3,
        floor: float | None = None,
        samples: int = 8,
        temperature: float = 1.0,
        max_answer_tokens: int = 24,
        supports_n: bool = True,
        seed: int = 0,
        vision: bool = False,
        embedder: Any = "auto",
        min_similarity: float = 0.5,
        system_prompt: str = SYSTEM_PROMPT,
        extra_params: dict[str, Any] | None = None,
        timeout: float = 30.0,
        retries: int = 3,
        backoff: float = 0.5,
        **kw: Any,
    ):
        super().__init__(**kw)
        if not base_url:
            raise ConfigError("the openai prior needs base_url (no endpoint is contacted by default)")
        if mode not in ("logprobs", "sample"):
            raise UnknownNameError("openai prior mode", mode, ("logprobs", "sample"))
        if not 1 <= top_logprobs <= 20:
            raise ConfigError("top_logprobs must be in 1..20 (the OpenAI API's limit)")
        if samples < 1 or answer_tokens < 1:
            raise ConfigError("samples and answer_tokens must be >= 1")
        if floor is not None and not 0 < floor < 1:
            raise ConfigError("floor must be in (0, 1)")
        refuse_secrets("extra_params", extra_params)
        self.chat = ChatClient(
            base_url, model or "", api_key_env=api_key_env, timeout=timeout, retries=retries, backoff=backoff
        )
        self.mode = mode
        self.top_logprobs = int(top_logprobs)
        self.answer_tokens = int(answer_tokens)
        self.floor = floor
        self.samples = int(samples)
        self.temperature = float(temperature)
        self.max_answer_tokens = int(max_answer_tokens)
        self.supports_n = bool(supports_n)
        self.seed = int(seed)
        self.vision = bool(vision)
        self.accepts_images = self.vision
        self._embedder_spec = embedder
        self._embedder = None
        self.min_similarity = float(min_similarity)
        self.system_prompt = system_prompt
        self.extra_params = dict(extra_params or {})
        self.stats.update({"images_sent": 0, "unmatched": 0, "floored_labels": 0})

    def __repr__(self) -> str:
        return f"OpenAIPrior(mode={self.mode!r}, chat={self.chat!r})"

    # -- prompt --------------------------------------------------------------------------------
    def messages(self, obs: Observation, instruction: str, texts: list[str]) -> list[dict[str, Any]]:
        prompt = build_prior_prompt(
            instruction, obs.description, texts, labelled=self.mode == "logprobs"
        )
        rgb = obs.rgb if self.vision else None
        if rgb is not None:
            self.stats["images_sent"] += 1
        return [{"role": "system", "content": self.system_prompt}, user_message(prompt, rgb)]

    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        msgs = self.messages(obs, instruction, texts)
        try:
            if self.mode == "logprobs":
                return self._from_logprobs(msgs, texts)
            return self._from_samples(msgs, texts)
        except (KeyError, TypeError, AttributeError, IndexError, ValueError) as e:
            # an answer of the wrong shape (e.g. a choice that is not an object)
            raise HttpError("malformed", f"malformed answer: {type(e).__name__}: {e}") from None

    # -- logprobs ------------------------------------------------------------------------------
    def _from_logprobs(self, msgs: list[dict[str, Any]], texts: list[str]) -> np.ndarray:
        labels = labels_for(len(texts))
        resp = self.chat.complete(
            msgs,
            max_tokens=self.answer_tokens,
            temperature=0.0,
            logprobs=True,
            top_logprobs=self.top_logprobs,
            **self.extra_params,
        )
        choice = resp["choices"][0]
        choice_text(choice)  # raises on a refusal
        content = ((choice.get("logprobs") or {}).get("content")) or []
        if not isinstance(content, list) or not content:
            raise HttpError("no_logprobs", "the answer carries no logprobs (does the server support them?)")
        return self.label_probabilities(content, labels)

    def label_probabilities(self, content: list[dict[str, Any]], labels: list[str]) -> np.ndarray:
        """Label probabilities from an answer's per-token ``top_logprobs`` (see the module doc)."""
        index = {lab: i for i, lab in enumerate(labels)}
        for pos in content:
            tops = pos.get("top_logprobs") if isinstance(pos, dict) else None
            if not isinstance(tops, list) or not tops:
                continue
            p = np.zeros(len(labels))
            listed: list[float] = []
            for t in tops:
                try:
                    tok, lp = str(t["token"]), float(t["logprob"])
                except (KeyError, TypeError, ValueError):
                    continue
                if not np.isfinite(lp):
                    continue
                listed.append(float(np.exp(lp)))
                i = index.get(tok.strip(_STRIP))
                if i is not None:
                    p[i] += np.exp(lp)
            if p.sum() <= 0:
                continue  # e.g. a leading space or "The": look at the next position
            floor = self.floor if self.floor is not None else 0.5 * min(listed)
            missing = p == 0
            self.stats["floored_labels"] += int(missing.sum())
            p[missing] = floor
            return p / p.sum()
        raise HttpError("no_label", "no answer label among the top logprobs")

    # -- sampling ------------------------------------------------------------------------------
    def _from_samples(self, msgs: list[dict[str, Any]], texts: list[str]) -> np.ndarray:
        choices = self.chat.samples(
            msgs,
            self.samples,
            supports_n=self.supports_n,
            seed=self.seed,
            temperature=self.temperature,
            max_tokens=self.max_answer_tokens,
            **self.extra_params,
        )
        counts = np.zeros(len(texts))
        refusals = 0
        for c in choices:
            try:
                answer = choice_text(c)
            except HttpError:
                refusals += 1
                continue
            i = self.match(answer, texts)
            if i is None:
                self.stats["unmatched"] += 1
            else:
                counts[i] += 1
        if counts.sum() == 0:
            kind = "refusal" if refusals == len(choices) else "unmatched"
            raise HttpError(kind, f"none of {len(choices)} sampled answers matched an action")
        return counts

    def match(self, answer: str, texts: list[str]) -> int | None:
        """The action an answer names: exact words, then containment, then nearest embedding."""
        a = _words(answer.splitlines()[0] if answer.strip() else "")
        if not a:
            return None
        words = [_words(t) for t in texts]
        if a in words:
            return words.index(a)
        inside = [i for i, w in enumerate(words) if w and w in a]
        if inside:  # the longest action text the answer contains
            return max(inside, key=lambda i: len(words[i]))
        emb = self._get_embedder()
        if emb is None:
            return None
        i, sim = emb.nearest(a, texts)
        return i if sim >= self.min_similarity else None

    def _get_embedder(self):
        if self._embedder is None and self._embedder_spec not in (None, False):
            from uamcts.models.priors.embedding import shared_embedder

            spec = self._embedder_spec
            if spec == "auto":
                try:
                    self._embedder = shared_embedder(None)
                except (ConfigError, BackendError):
                    self._embedder_spec = None  # not installed: exact matching only
                    return None
            elif isinstance(spec, (str, os.PathLike)):
                self._embedder = shared_embedder(spec)
            else:
                self._embedder = spec  # anything with .nearest(text, candidates)
        return self._embedder

    # -- bookkeeping ---------------------------------------------------------------------------
    def _cache_extra(self) -> str:
        return "|".join(
            map(str, (self.name, self.chat.model, self.mode, self.samples, self.temperature,
                      self.vision, self.top_logprobs, self.system_prompt))
        )

    def info(self) -> dict[str, Any]:
        return {
            **super().info(),
            "model": self.chat.model,
            "endpoint": self.chat.http.base_url,
            "mode": self.mode,
            "samples": self.samples if self.mode == "sample" else None,
            "temperature": self.temperature if self.mode == "sample" else 0.0,
            "http": dict(self.chat.http.stats),
        }
