"""The hf prior and scorer through the real loading code, on tiny random models built here.

A word-level tokenizer (digits split, so "10" is two tokens), a 2-layer Llama causal LM, and a
LLaVA image-text model (tiny CLIP vision tower + tiny Llama) are built from configs, saved in a
temporary folder, and loaded back by ``HFPrior`` / ``HFScorer`` offline.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from optional import need_module  # noqa: E402

torch = need_module("torch", module_level=True)
transformers = need_module("transformers", module_level=True)

from uamcts.errors import ConfigError  # noqa: E402
from uamcts.models import Observation, describe, make_prior, make_scorer  # noqa: E402
from uamcts.models.priors.base import SYSTEM_PROMPT, build_prior_prompt  # noqa: E402
from uamcts.models.scorers.hf_scorer import build_hf_progress_prompt  # noqa: E402
from uamcts.domain.state import State  # noqa: E402
from uamcts.domain.vocabulary import ACTIONS, action  # noqa: E402

FEW = [action(n) for n in ("navigate(cabinet)", "open(cabinet)", "pickup(mug)", "put(microwave)")]
TASK = "put the mug in the microwave"
SPECIAL = ["<unk>", "<pad>", "<s>", "</s>", "<|im_start|>", "<|im_end|>", "<image>"]
TEMPLATE = (
    "{% for m in messages %}<|im_start|>{{ m['role'] }}\n"
    "{% if m['content'] is string %}{{ m['content'] }}{% else %}"
    "{% for c in m['content'] %}{% if c['type'] == 'image' %}<image>{% else %}{{ c['text'] }}{% endif %}"
    "{% endfor %}{% endif %}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)


def _tokenizer():
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import PreTrainedTokenizerFast

    pre = pre_tokenizers.Sequence([pre_tokenizers.Whitespace(), pre_tokenizers.Digits(individual_digits=True)])
    corpus = [a.text for a in ACTIONS] + [SYSTEM_PROMPT, "user assistant system Answer Next action"]
    state = State.from_facts(["at(sink)", "holding(mug)", "in(apple,fridge)", "open(fridge)", "is_on(faucet)"])
    corpus += [build_prior_prompt(TASK, describe(state), [a.text for a in ACTIONS]),
               build_hf_progress_prompt(TASK, describe(state)), "0 1 2 3 4 5 6 7 8 9"]
    words = dict.fromkeys(w for line in corpus for w, _ in pre.pre_tokenize_str(line))
    vocab = {t: i for i, t in enumerate(SPECIAL)}
    for w in words:
        vocab.setdefault(w, len(vocab))
    tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre
    fast = PreTrainedTokenizerFast(
        tokenizer_object=tok, unk_token="<unk>", pad_token="<pad>", bos_token="<s>", eos_token="</s>",
        additional_special_tokens=["<|im_start|>", "<|im_end|>", "<image>"],
    )
    fast.chat_template = TEMPLATE
    return fast


def _llama_config(vocab_size):
    from transformers import LlamaConfig

    return LlamaConfig(vocab_size=vocab_size, hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                       num_attention_heads=2, num_key_value_heads=2, max_position_embeddings=4096,
                       pad_token_id=1, bos_token_id=2, eos_token_id=3)


@pytest.fixture(scope="module")
def causal_dir(tmp_path_factory):
    from transformers import LlamaForCausalLM

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("tiny_causal_lm")
    tok = _tokenizer()
    LlamaForCausalLM(_llama_config(len(tok))).save_pretrained(d)
    tok.save_pretrained(d)
    return d


@pytest.fixture(scope="module")
def vlm_dir(tmp_path_factory):
    from transformers import CLIPVisionConfig, LlavaConfig, LlavaForConditionalGeneration, LlavaProcessor

    try:
        from transformers import CLIPImageProcessorPil as ImageProcessor
    except ImportError:  # older transformers
        from transformers import CLIPImageProcessor as ImageProcessor

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("tiny_vlm")
    tok = _tokenizer()
    image_id = tok.convert_tokens_to_ids("<image>")
    vision = CLIPVisionConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=2,
                              image_size=32, patch_size=16, projection_dim=32)
    cfg = LlavaConfig(vision_config=vision, text_config=_llama_config(len(tok)), image_token_id=image_id,
                      image_token_index=image_id, vision_feature_select_strategy="default",
                      vision_feature_layer=-1)
    LlavaForConditionalGeneration(cfg).save_pretrained(d)
    proc = LlavaProcessor(
        image_processor=ImageProcessor(size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}),
        tokenizer=tok, patch_size=16, vision_feature_select_strategy="default", num_additional_image_tokens=1,
        chat_template=TEMPLATE, image_token="<image>",
    )
    proc.save_pretrained(d)
    return d


@pytest.fixture
def obs():
    rgb = np.random.default_rng(0).integers(0, 255, (48, 64, 3), dtype=np.uint8)
    return Observation(State.from_facts(["at(cabinet)", "in(mug,cabinet)"]), rgb=rgb)


# -- prior -------------------------------------------------------------------------------------


def test_hf_prior_scores_each_action_string(causal_dir, obs):
    p = make_prior("hf", model_dir=causal_dir, mix=0.0)
    probs, u = p.distribution(obs, TASK, FEW)
    assert probs.shape == (4,) and probs.sum() == pytest.approx(1) and probs.min() > 0
    assert p.stats["fallbacks"] == 0 and p.use_chat_template
    scores = p.action_scores(obs, TASK, [a.text for a in FEW])
    np.testing.assert_allclose(probs, np.exp(scores - scores.max()) / np.exp(scores - scores.max()).sum())
    # batching does not change the scores (right padding is masked)
    p1 = make_prior("hf", model_dir=causal_dir, mix=0.0, batch_size=1)
    np.testing.assert_allclose(p1.action_scores(obs, TASK, [a.text for a in FEW]), scores, rtol=1e-4, atol=1e-5)
    # a manual check of the length-normalised log-likelihood of one action
    ids, _ = p.prefix(obs, TASK, [a.text for a in FEW])
    cont = p.tokenizer(FEW[2].text, add_special_tokens=False)["input_ids"]
    with torch.inference_mode():
        logp = torch.log_softmax(p.model(input_ids=torch.tensor([ids + cont])).logits[0].float(), -1)
    manual = np.mean([logp[len(ids) - 1 + i, t].item() for i, t in enumerate(cont)])
    assert scores[2] == pytest.approx(manual, abs=1e-4)


def test_hf_prior_without_chat_template_and_all_actions(causal_dir, obs):
    p = make_prior("hf", model_dir=causal_dir, use_chat_template=False, batch_size=32)
    probs, _ = p.distribution(obs, TASK, ACTIONS)
    assert probs.shape == (len(ACTIONS),) and probs.sum() == pytest.approx(1)


def _recompute_scores(p, obs, task, texts, batch_size=16):
    """The hf prior's scoring before the cached prefix (the reference): for each action the whole
    prompt + action sequence from scratch, right-padded batches, one forward pass per batch."""
    prefix, sep = p.prefix(obs, task, texts)
    conts = [p.tokenizer(sep + t, add_special_tokens=False)["input_ids"] for t in texts]
    pad = p.tokenizer.pad_token_id
    scores = np.zeros(len(texts))
    with torch.inference_mode():
        for start in range(0, len(texts), batch_size):
            chunk = conts[start : start + batch_size]
            seqs = [prefix + c for c in chunk]
            width = max(len(s) for s in seqs)
            ids = torch.full((len(seqs), width), pad, dtype=torch.long)
            mask = torch.zeros((len(seqs), width), dtype=torch.long)
            for i, s in enumerate(seqs):
                ids[i, : len(s)] = torch.tensor(s)
                mask[i, : len(s)] = 1
            logp = torch.log_softmax(p.model(input_ids=ids, attention_mask=mask).logits.float(), dim=-1)
            for i, c in enumerate(chunk):
                pos = torch.arange(len(prefix) - 1, len(prefix) - 1 + len(c))
                lp = logp[i, pos, torch.tensor(c)].sum().item()
                scores[start + i] = lp / len(c) if p.length_norm else lp
    return scores


def _softmax(s):
    e = np.exp(s - s.max())
    return e / e.sum()


@pytest.mark.parametrize("chat, length_norm, batch_size", [(True, True, 16), (False, True, 7), (True, False, 64)])
def test_cached_prefix_equals_recomputing_the_prompt(causal_dir, obs, chat, length_norm, batch_size):
    """One prompt pass, every action scored from its cache: the same probabilities (to 1e-5) as
    recomputing prompt + action for each of the 51 actions."""
    p = make_prior("hf", model_dir=causal_dir, mix=0.0, use_chat_template=chat, length_norm=length_norm,
                   batch_size=batch_size)
    texts = [a.text for a in ACTIONS]
    assert len({len(p.tokenizer(t, add_special_tokens=False)["input_ids"]) for t in texts}) > 2  # ragged
    ref = _recompute_scores(p, obs, TASK, texts)
    np.testing.assert_allclose(p.action_scores(obs, TASK, texts), ref, rtol=0, atol=1e-5)
    probs, _ = p.distribution(obs, TASK, ACTIONS)
    np.testing.assert_allclose(probs, _softmax(ref), rtol=0, atol=1e-5)
    assert p.stats["prefix_passes"] == 2 and p.stats["fallbacks"] == 0  # one prompt pass a question


def test_cached_prefix_is_faster_than_recomputing(causal_dir, obs):
    """The speed-up on the tiny model, 51 actions (printed; the docs quote it)."""
    p = make_prior("hf", model_dir=causal_dir, mix=0.0)
    texts = [a.text for a in ACTIONS]
    p.action_scores(obs, TASK, texts), _recompute_scores(p, obs, TASK, texts)  # warm-up

    def best(f, k=3):
        times = []
        for _ in range(k):
            t0 = time.perf_counter()
            f()
            times.append(time.perf_counter() - t0)
        return min(times)

    old = best(lambda: _recompute_scores(p, obs, TASK, texts))
    new = best(lambda: p.action_scores(obs, TASK, texts))
    print(f"hf prior, tiny model, 51 actions: recompute {old * 1e3:.0f} ms, cached prefix {new * 1e3:.0f} ms, "
          f"{old / new:.1f}x")
    assert new < old


def test_hf_needs_a_local_directory(tmp_path):
    with pytest.raises(ConfigError):
        make_prior("hf", model_dir="HuggingFaceTB/SmolLM2-135M-Instruct")  # a hub id is never fetched
    with pytest.raises(ConfigError):
        make_prior("hf", model_dir=tmp_path)
    with pytest.raises(ConfigError):
        make_scorer("hf")


# -- scorer ------------------------------------------------------------------------------------


def test_hf_scorer_on_a_causal_lm(causal_dir, obs):
    s = make_scorer("hf", model_dir=causal_dir)
    assert not s.accepts_images
    assert [len(a) for a in s._answers][-1] == 2  # "10" is two tokens: the multi-token path
    phi, u = s.score([obs, Observation(State.from_facts(["at(sink)"]))], TASK)
    assert phi.shape == (2,) and np.all((0 <= phi) & (phi <= 1)) and np.all((0 < u) & (u <= 0.25))
    lp = s.answer_logprobs(obs, TASK)
    p = np.exp(lp - lp.max())
    p /= p.sum()
    assert phi[0] == pytest.approx(float((p * np.arange(11) / 10).sum()))


def test_hf_scorer_on_an_image_text_model(vlm_dir, obs):
    s = make_scorer("hf", model_dir=vlm_dir, uncertainty="entropy")
    assert s.accepts_images and s.processor is not None
    inputs = s.inputs(obs, TASK)
    assert "pixel_values" in inputs
    phi, u = s.score([obs], TASK)
    assert 0 <= phi[0] <= 1 and 0 < u[0] <= np.log(11)
    # the frame matters to the model
    other = Observation(obs.state, rgb=np.zeros_like(obs.rgb))
    assert not np.allclose(s.answer_logprobs(obs, TASK), s.answer_logprobs(other, TASK))
    # without a frame the text-only prompt is used
    phi2, _ = s.score([Observation(State.from_facts(["at(sink)"]))], TASK)
    assert 0 <= phi2[0] <= 1 and s.stats["fallbacks"] == 0


def test_model_errors_are_counted_fallbacks(causal_dir, obs, monkeypatch):
    p = make_prior("hf", model_dir=causal_dir)
    s = make_scorer("hf", model_dir=causal_dir)

    def boom(*a, **k):
        raise RuntimeError("index out of range in self")

    monkeypatch.setattr(p.model, "forward", boom)
    monkeypatch.setattr(s.model, "forward", boom)
    probs, u = p.distribution(obs, TASK, FEW)
    assert np.allclose(probs, 0.25) and p.stats["fallback_reasons"] == {"model_error": 1}
    phi, uv = s.score([obs], TASK)
    assert phi[0] == 0.5 and uv[0] == 0.25 and s.stats["fallback_reasons"] == {"model_error": 1}
