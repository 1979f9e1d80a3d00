"""SayCan-style prior from a local transformers causal language model.

For every candidate action the model scores log P(action text | prompt), summed over the
action's tokens and divided by their number (length normalisation, so long action texts are not
penalised); the prior is ``softmax(score / temperature)``. The prompt is the instruction, the
scene description and the (unlabelled) list of candidates; with a chat template the question is
a user turn and the action is the assistant's answer, else the action follows "Next action:".

The prompt is evaluated once per question: its ``past_key_values`` are kept and every action's
continuation is scored from them in batches of ``batch_size`` (``stats["prefix_passes"]`` counts
the prompt passes), instead of running prompt + action from scratch for each of the A actions.

``model_dir`` must be a local directory (config.json, weights, tokenizer): it is never taken for
a hub id, and loading runs with ``HF_HUB_OFFLINE=1`` and ``local_files_only``.
"""

from __future__ import annotations

import copy
import inspect
import os
import threading
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError
from uamcts.models.observation import Observation
from uamcts.models.priors.base import SYSTEM_PROMPT, PriorBackend, build_prior_prompt
from uamcts.models.priors.embedding import local_model_dir


def load_causal_lm(model_dir: str | os.PathLike, device: str = "cpu", dtype: str | None = None):
    """Tokenizer and model from a local directory, offline."""
    path = local_model_dir(model_dir)
    import torch
    from transformers import AutoModelForCausalLM, AutoTokenizer

    kw: dict[str, Any] = {"local_files_only": True}
    if dtype is not None:
        kw["dtype"] = getattr(torch, dtype)
    try:
        tok = AutoTokenizer.from_pretrained(str(path), local_files_only=True)
        model = AutoModelForCausalLM.from_pretrained(str(path), **kw).to(device)
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"cannot load a causal LM from {path}: {e}") from e
    model.eval()
    return tok, model


class HFPrior(PriorBackend):
    name = "hf"

    def __init__(
        self,
        *,
        model_dir: str | os.PathLike | None = None,
        device: str = "cpu",
        dtype: str | None = None,
        batch_size: int = 16,
        temperature: float = 1.0,
        length_norm: bool = True,
        use_chat_template: bool = True,
        system_prompt: str = SYSTEM_PROMPT,
        **kw: Any,
    ):
        super().__init__(**kw)
        if model_dir is None:
            raise ConfigError("the hf prior needs model_dir, a local causal LM directory")
        if temperature <= 0 or batch_size < 1:
            raise ConfigError("temperature must be > 0 and batch_size >= 1")
        import torch

        self._torch = torch
        self.model_dir = str(model_dir)
        self.tokenizer, self.model = load_causal_lm(model_dir, device, dtype)
        self.device = device
        self.batch_size = int(batch_size)
        self.temperature = float(temperature)
        self.length_norm = bool(length_norm)
        self.system_prompt = system_prompt
        self.use_chat_template = bool(use_chat_template) and bool(
            getattr(self.tokenizer, "chat_template", None)
        )
        self._lock = threading.Lock()
        self.stats.update({"prefix_passes": 0})
        # the forward argument that takes a KV cache: ``cache`` in transformers >= 5.x (where
        # ``past_key_values`` is deprecated), ``past_key_values`` before
        params = inspect.signature(self.model.forward).parameters
        self._cache_arg = "cache" if "cache" in params else "past_key_values"

    def prefix(self, obs: Observation, instruction: str, texts: list[str]) -> tuple[list[int], str]:
        """Token ids of the prompt, and the separator put before each action text."""
        prompt = build_prior_prompt(instruction, obs.description, texts, labelled=False)
        tok = self.tokenizer
        if self.use_chat_template:
            msgs = [{"role": "system", "content": self.system_prompt}, {"role": "user", "content": prompt}]
            text = tok.apply_chat_template(msgs, add_generation_prompt=True, tokenize=False)
            return tok(text, add_special_tokens=False)["input_ids"], ""
        return tok(prompt + "\nNext action:", add_special_tokens=True)["input_ids"], " "

    def action_scores(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        """Length-normalised log-likelihood of each action text after the prompt.

        The prompt's forward pass runs once (its ``past_key_values`` kept); every action's
        continuation is then scored from that cache, ``batch_size`` continuations at a time (the
        cache repeated along the batch, the continuations right-padded and masked). The first
        token of every action is read from the prompt's last logits, so a continuation of L
        tokens costs L - 1 positions of the batched pass.
        """
        torch = self._torch
        prefix, sep = self.prefix(obs, instruction, texts)
        conts = [self.tokenizer(sep + t, add_special_tokens=False)["input_ids"] for t in texts]
        if any(len(c) == 0 for c in conts):
            raise BackendError("an action text has no tokens")
        pad = self.tokenizer.pad_token_id
        if pad is None:
            pad = self.tokenizer.eos_token_id if self.tokenizer.eos_token_id is not None else 0
        n_prefix = len(prefix)
        scores = np.zeros(len(texts))
        with self._lock, torch.inference_mode():
            out = self.model(input_ids=torch.tensor([prefix], device=self.device), use_cache=True)
            cache = getattr(out, "cache", None)  # transformers >= 5.x; before: past_key_values
            if cache is None:
                cache = out.past_key_values
            first = torch.log_softmax(out.logits[0, -1].float(), dim=-1)  # P(first action token)
            self.stats["prefix_passes"] += 1
            for start in range(0, len(texts), self.batch_size):
                chunk = conts[start : start + self.batch_size]
                lps = [[first[c[0]].item()] for c in chunk]
                width = max(len(c) for c in chunk) - 1  # the last token of each is only a target
                if width > 0:
                    b = len(chunk)
                    ids = torch.full((b, width), pad, dtype=torch.long)
                    mask = torch.zeros((b, n_prefix + width), dtype=torch.long)
                    mask[:, :n_prefix] = 1
                    for i, c in enumerate(chunk):
                        ids[i, : len(c) - 1] = torch.tensor(c[:-1])
                        mask[i, n_prefix : n_prefix + len(c) - 1] = 1
                    past = copy.deepcopy(cache)  # the forward pass grows it: each chunk its own copy
                    past.batch_repeat_interleave(b)
                    pos = torch.arange(n_prefix, n_prefix + width).expand(b, width)
                    logits = self.model(input_ids=ids.to(self.device), attention_mask=mask.to(self.device),
                                        position_ids=pos.to(self.device), use_cache=True,
                                        **{self._cache_arg: past}).logits
                    logp = torch.log_softmax(logits.float(), dim=-1)
                    for i, c in enumerate(chunk):
                        if len(c) > 1:
                            steps = torch.arange(len(c) - 1)
                            lps[i] += logp[i, steps, torch.tensor(c[1:])].tolist()
                for i, (c, lp) in enumerate(zip(chunk, lps)):
                    total = float(sum(lp))
                    scores[start + i] = total / len(c) if self.length_norm else total
        return scores

    def _probabilities(self, obs: Observation, instruction: str, texts: list[str]) -> np.ndarray:
        try:
            s = self.action_scores(obs, instruction, texts) / self.temperature
        except (RuntimeError, IndexError) as e:  # e.g. a prompt longer than the model's context
            err = BackendError(f"the model failed: {e}")
            err.kind = "model_error"
            raise err from e
        if not np.all(np.isfinite(s)):
            raise BackendError("non-finite log-likelihoods")
        return np.exp(s - s.max())

    def _cache_extra(self) -> str:
        return f"hf|{self.model_dir}|{self.temperature}|{self.length_norm}|{self.use_chat_template}"

    def info(self) -> dict[str, Any]:
        return {**super().info(), "model_dir": self.model_dir, "temperature": self.temperature,
                "length_norm": self.length_norm}
