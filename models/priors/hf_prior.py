"""SayCan-style prior from a local transformers causal language model.

For every candidate action the model scores log P(action text | prompt), summed over the
action's tokens and divided by their number (length normalisation, so long action texts are not
penalised); the prior is ``softmax(score / temperature)``. The prompt is the instruction, the
scene description and the (unlabelled) list of candidates; with a chat template the question is
a user turn and the action is the assistant's answer, else the action follows "Next action:".

``model_dir`` must be a local directory (config.json, weights, tokenizer): it is never taken for
a hub id, and loading runs with ``HF_HUB_OFFLINE=1`` and ``local_files_only``.
"""

from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError
from uamcts.models.observation import Observation
from uamcts.models.priors.base import SYSTEM_PROMPT, Prior, build_prior_prompt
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


class HFPrior(Prior):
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
        """Length-normalised log-likelihood of each action text after the prompt."""
        torch = self._torch
        prefix, sep = self.prefix(obs, instruction, texts)
        conts = [self.tokenizer(sep + t, add_special_tokens=False)["input_ids"] for t in texts]
        if any(len(c) == 0 for c in conts):
            raise BackendError("an action text has no tokens")
        pad = self.tokenizer.pad_token_id
        if pad is None:
            pad = self.tokenizer.eos_token_id if self.tokenizer.eos_token_id is not None else 0
        scores = np.zeros(len(texts))
        with self._lock, torch.inference_mode():
            for start in range(0, len(texts), self.batch_size):
                chunk = conts[start : start + self.batch_size]
                seqs = [prefix + c for c in chunk]
                width = max(len(s) for s in seqs)
                ids = torch.full((len(seqs), width), pad, dtype=torch.long)
                mask = torch.zeros((len(seqs), width), dtype=torch.long)
                for i, s in enumerate(seqs):
                    ids[i, : len(s)] = torch.tensor(s)
                    mask[i, : len(s)] = 1
                logits = self.model(input_ids=ids.to(self.device), attention_mask=mask.to(self.device)).logits
                logp = torch.log_softmax(logits.float(), dim=-1)
                for i, c in enumerate(chunk):
                    pos = torch.arange(len(prefix) - 1, len(prefix) - 1 + len(c))
                    tgt = torch.tensor(c)
                    lp = logp[i, pos, tgt].sum().item()
                    scores[start + i] = lp / len(c) if self.length_norm else lp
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
