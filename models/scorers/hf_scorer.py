"""Progress from a local transformers model directory: a vision-language model, or a causal LM.

The model is asked "How much of the task is complete, from 0 to 10?" with the frame (when the
directory has an image processor and the observation a frame) and the scene description; the
answer distribution over the 11 answers "0".."10" is read from the model's own likelihoods, not
sampled: P(k) is proportional to P(answer text k | prompt), with one forward pass for all
single-token answers and one more per multi-token answer. phi = E[k / 10], u_vlm = Var[k / 10]
(or the entropy of P, ``uncertainty="entropy"``). Deterministic, and one call per observation.

Loading: ``AutoProcessor`` + ``AutoModelForImageTextToText`` where the directory has an image
processor, else ``AutoTokenizer`` + ``AutoModelForCausalLM``; always ``local_files_only`` with
``HF_HUB_OFFLINE=1``, and ``model_dir`` must be a local directory (never a hub id).
"""

from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError
from uamcts.models.observation import Observation
from uamcts.models.priors.embedding import local_model_dir
from uamcts.models.scorers.base import BINS, ScorerBackend, distribution_stats

SYSTEM_PROMPT = "You judge how much of a household task a robot has completed."
ANSWERS = tuple(str(i) for i in range(11))


def build_hf_progress_prompt(instruction: str, description: str | None) -> str:
    lines = [f"Task: {instruction}"]
    if description:
        lines.append(f"Scene: {description}")
    lines.append(
        "How much of the task is complete, on a scale from 0 (nothing done) to 10 (task complete)? "
        "Answer with one number."
    )
    return "\n".join(lines)


def load_vlm_or_lm(model_dir: str | os.PathLike, device: str = "cpu", dtype: str | None = None):
    """(processor or None, tokenizer, model) from a local directory, offline."""
    path = local_model_dir(model_dir)
    import torch
    import transformers as tf

    kw: dict[str, Any] = {"local_files_only": True}
    if dtype is not None:
        kw["dtype"] = getattr(torch, dtype)
    has_images = any((path / f).is_file() for f in ("preprocessor_config.json", "processor_config.json"))
    try:
        if has_images:
            processor = tf.AutoProcessor.from_pretrained(str(path), local_files_only=True)
            if getattr(processor, "image_processor", None) is None:
                processor = None
        else:
            processor = None
        if processor is not None:
            model = tf.AutoModelForImageTextToText.from_pretrained(str(path), **kw)
            tokenizer = processor.tokenizer
        else:
            tokenizer = tf.AutoTokenizer.from_pretrained(str(path), local_files_only=True)
            model = tf.AutoModelForCausalLM.from_pretrained(str(path), **kw)
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"cannot load a vision-language or causal LM from {path}: {e}") from e
    model.to(device).eval()
    return processor, tokenizer, model


class HFScorer(ScorerBackend):
    name = "hf"

    def __init__(
        self,
        *,
        model_dir: str | os.PathLike | None = None,
        device: str = "cpu",
        dtype: str | None = None,
        send_description: bool = True,
        use_chat_template: bool = True,
        system_prompt: str = SYSTEM_PROMPT,
        **kw: Any,
    ):
        super().__init__(**kw)
        if model_dir is None:
            raise ConfigError("the hf scorer needs model_dir, a local model directory")
        import torch

        self._torch = torch
        self.model_dir = str(model_dir)
        self.processor, self.tokenizer, self.model = load_vlm_or_lm(model_dir, device, dtype)
        self.accepts_images = self.processor is not None
        self.device = device
        self.send_description = bool(send_description)
        self.system_prompt = system_prompt
        template_owner = self.processor if self.processor is not None else self.tokenizer
        self.use_chat_template = bool(use_chat_template) and bool(getattr(template_owner, "chat_template", None))
        self._answers = [self.tokenizer(a, add_special_tokens=False)["input_ids"] for a in ANSWERS]
        if any(len(a) == 0 for a in self._answers):
            raise ConfigError(f"the tokenizer of {model_dir} cannot encode the digits 0-10")
        self._lock = threading.Lock()

    # -- inputs --------------------------------------------------------------------------------
    def inputs(self, obs: Observation, instruction: str) -> dict[str, Any]:
        text = build_hf_progress_prompt(instruction, obs.description if self.send_description else None)
        image = None
        if self.processor is not None and obs.rgb is not None:
            from PIL import Image

            image = Image.fromarray(obs.rgb, "RGB")
        if self.processor is not None:
            if self.use_chat_template:
                content: list[dict[str, Any]] = [{"type": "image"}] if image is not None else []
                content.append({"type": "text", "text": text})
                msgs = [{"role": "system", "content": [{"type": "text", "text": self.system_prompt}]},
                        {"role": "user", "content": content}]
                prompt = self.processor.apply_chat_template(msgs, add_generation_prompt=True, tokenize=False)
            else:
                token = getattr(self.processor, "image_token", "<image>")
                prompt = (f"{token}\n" if image is not None else "") + text + "\nAnswer: "
            kw: dict[str, Any] = {"text": [prompt], "return_tensors": "pt"}
            if image is not None:
                kw["images"] = [image]
            return dict(self.processor(**kw))
        if self.use_chat_template:
            msgs = [{"role": "system", "content": self.system_prompt}, {"role": "user", "content": text}]
            prompt = self.tokenizer.apply_chat_template(msgs, add_generation_prompt=True, tokenize=False)
            return dict(self.tokenizer(prompt, add_special_tokens=False, return_tensors="pt"))
        return dict(self.tokenizer(text + "\nAnswer: ", return_tensors="pt"))

    def _extend(self, inputs: dict[str, Any], tokens: list[int]) -> dict[str, Any]:
        """The inputs with ``tokens`` appended to the text (masks and type ids extended)."""
        torch = self._torch
        ids = inputs["input_ids"]
        add = torch.tensor([tokens], dtype=ids.dtype)
        out = dict(inputs)
        for k, v in inputs.items():
            if torch.is_tensor(v) and v.dim() == 2 and v.shape == ids.shape:
                fill = add if k == "input_ids" else torch.full_like(add, 1 if k == "attention_mask" else 0, dtype=v.dtype)
                out[k] = torch.cat([v, fill], dim=1)
        return out

    def answer_logprobs(self, obs: Observation, instruction: str) -> np.ndarray:
        """log P(answer k | prompt) for k = 0..10."""
        torch = self._torch
        inputs = self.inputs(obs, instruction)
        with self._lock, torch.inference_mode():
            dev = {k: (v.to(self.device) if torch.is_tensor(v) else v) for k, v in inputs.items()}
            last = torch.log_softmax(self.model(**dev).logits[0, -1].float(), -1)
            scores = np.zeros(len(ANSWERS))
            for j, toks in enumerate(self._answers):
                lp = float(last[toks[0]])
                if len(toks) > 1:
                    ext = self._extend(inputs, toks[:-1])
                    ext = {k: (v.to(self.device) if torch.is_tensor(v) else v) for k, v in ext.items()}
                    logits = self.model(**ext).logits[0].float()
                    n0 = inputs["input_ids"].shape[1]
                    logp = torch.log_softmax(logits[n0 - 1 : n0 - 1 + len(toks)], -1)
                    lp = float(sum(logp[i, t] for i, t in enumerate(toks)))
                scores[j] = lp
        return scores

    def _score_batch(self, observations: list[Observation], task: object, instruction: str):
        out: list[tuple[float, float] | BackendError] = []
        for obs in observations:
            try:
                s = self.answer_logprobs(obs, instruction)
            except (RuntimeError, IndexError) as e:  # e.g. a prompt longer than the context
                err = BackendError(f"the model failed: {e}")
                err.kind = "model_error"
                out.append(err)
                continue
            if not np.all(np.isfinite(s)):
                out.append(BackendError("non-finite answer likelihoods"))
                continue
            p = np.exp(s - s.max())
            mean, var, ent = distribution_stats(p, BINS)
            out.append((mean, var if self.uncertainty == "variance" else ent))
        return out

    def _cache_extra(self) -> str:
        return f"hf|{self.model_dir}|{self.send_description}|{self.uncertainty}|{self.use_chat_template}"

    def info(self) -> dict[str, Any]:
        return {**super().info(), "model_dir": self.model_dir}
