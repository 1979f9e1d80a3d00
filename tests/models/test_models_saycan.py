"""The saycan product prior: P_LM(a | instruction, scene) x affordance(a | state).

The LM part is the ``hf`` prior on a tiny random Llama built here from a config (a word-level
tokenizer over the prompts' words), saved in a temporary folder and loaded back offline; the
affordance is the shipped world model's p_success (or the learned prior).
"""

from __future__ import annotations

import numpy as np
import pytest

from optional import need_module  # noqa: E402

torch = need_module("torch", module_level=True)
need_module("transformers", module_level=True)

from uamcts.errors import ConfigError, UnknownNameError  # noqa: E402
from uamcts.models import BackendFallbackError, Observation, describe, make_prior  # noqa: E402
from uamcts.models.priors.base import SYSTEM_PROMPT, build_prior_prompt  # noqa: E402
from uamcts.models.priors.saycan import LM_NAMES, SayCanPrior  # noqa: E402
from uamcts.domain.rules import applicable  # noqa: E402
from uamcts.domain.initial import initial_facts  # noqa: E402
from uamcts.domain.state import NUM_FEATURES, State  # noqa: E402
from uamcts.domain.tasks import get_task  # noqa: E402
from uamcts.domain.vocabulary import ACTIONS, action  # noqa: E402

T1 = get_task("T1")
SPECIAL = ["<unk>", "<pad>", "<s>", "</s>", "<|im_start|>", "<|im_end|>"]
TEMPLATE = ("{% for m in messages %}<|im_start|>{{ m['role'] }}\n{{ m['content'] }}<|im_end|>\n{% endfor %}"
            "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")


@pytest.fixture(scope="module")
def t1_state():
    """T1's symbolic start (galley, seed 0): the robot at the trash can, its hand empty."""
    return State(initial_facts(T1), np.zeros(NUM_FEATURES, np.float32))


@pytest.fixture(scope="module")
def tiny_lm(tmp_path_factory, t1_state):
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import LlamaConfig, LlamaForCausalLM, PreTrainedTokenizerFast

    pre = pre_tokenizers.Whitespace()
    corpus = [a.text for a in ACTIONS] + [SYSTEM_PROMPT, "user assistant system Next action",
                                          build_prior_prompt(T1.instruction, describe(t1_state),
                                                             [a.text for a in ACTIONS], labelled=False)]
    vocab = {t: i for i, t in enumerate(SPECIAL)}
    for line in corpus:
        for w, _ in pre.pre_tokenize_str(line):
            vocab.setdefault(w, len(vocab))
    tok = Tokenizer(models.WordLevel(vocab, unk_token="<unk>"))
    tok.pre_tokenizer = pre
    fast = PreTrainedTokenizerFast(tokenizer_object=tok, unk_token="<unk>", pad_token="<pad>", bos_token="<s>",
                                   eos_token="</s>", additional_special_tokens=["<|im_start|>", "<|im_end|>"])
    fast.chat_template = TEMPLATE
    torch.manual_seed(0)
    cfg = LlamaConfig(vocab_size=len(fast), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                      num_attention_heads=2, num_key_value_heads=2, max_position_embeddings=4096,
                      pad_token_id=1, bos_token_id=2, eos_token_id=3)
    d = tmp_path_factory.mktemp("saycan_tiny_lm")
    LlamaForCausalLM(cfg).save_pretrained(d)
    fast.save_pretrained(d)
    return str(d)


def _saycan(tiny_lm, **kw):
    return make_prior("saycan", lm="hf", lm_options={"model_dir": tiny_lm}, **{"mix": 0.0, **kw})


def test_product_puts_no_mass_on_what_the_world_model_calls_infeasible(tiny_lm, t1_state):
    p = _saycan(tiny_lm)
    obs = Observation(t1_state)
    probs, u = p.distribution(obs, T1, ACTIONS)
    assert probs.shape == (len(ACTIONS),) and probs.sum() == pytest.approx(1) and 0 < u < np.log(len(ACTIONS))
    assert p.stats["fallbacks"] == 0 and p.usage()["lm_fallbacks"] == 0
    lm, _ = p.lm.distribution(obs, T1, ACTIONS)
    aff = p.affordances(obs, [a.text for a in ACTIONS])
    _, p_success, _ = p._world_model.step([t1_state] * len(ACTIONS), [a.index for a in ACTIONS])
    np.testing.assert_allclose(aff, p_success)
    np.testing.assert_allclose(probs, lm * aff / (lm * aff).sum())  # the product, renormalised
    # put(microwave) with an empty hand: the world model says no, the product follows
    put = action("put(microwave)").index
    assert aff[put] < 1e-3 and probs[put] < 1e-4 and lm[put] > 1e-3
    infeasible = aff < 0.01
    assert infeasible.sum() >= 30 and lm[infeasible].sum() > 0.5  # the random LM likes them
    assert probs[infeasible].sum() < 0.02
    # and what the world model calls infeasible is what the symbolic domain forbids
    assert not np.any(applicable(t1_state.facts) & infeasible)
    assert probs[applicable(t1_state.facts)].sum() > 0.97


def test_weights_and_the_registry(tiny_lm, t1_state):
    obs = Observation(t1_state)
    texts = [a.text for a in ACTIONS]
    only_aff = _saycan(tiny_lm, lm_weight=0.0)
    aff = only_aff.affordances(obs, texts)
    np.testing.assert_allclose(only_aff.distribution(obs, T1, ACTIONS)[0], aff / aff.sum())
    only_lm = _saycan(tiny_lm, affordance_weight=0.0)
    lm, _ = only_lm.lm.distribution(obs, T1, ACTIONS)
    np.testing.assert_allclose(only_lm.distribution(obs, T1, ACTIONS)[0], lm, rtol=1e-9)
    sharp = _saycan(tiny_lm, affordance_weight=2.0)
    w = lm * aff**2
    np.testing.assert_allclose(sharp.distribution(obs, T1, ACTIONS)[0], w / w.sum(), rtol=1e-9)
    assert isinstance(only_lm, SayCanPrior) and LM_NAMES == ("hf", "llamacpp", "openai", "embedding")
    info = sharp.info()
    assert info["backend"] == "saycan" and info["lm"]["backend"] == "hf" and info["lm"]["model_dir"] == tiny_lm
    assert info["affordance"]["name"] == "world_model" and info["affordance"]["quantity"] == "p_success"
    assert info["affordance_weight"] == 2.0 and "affordance alone" in info["fallback"]
    # a cached answer: the LM is not asked twice for the same state, task and actions
    calls = sharp.lm.stats["backend_calls"]
    sharp.distribution(obs, T1, ACTIONS)
    assert sharp.lm.stats["backend_calls"] == calls and sharp.stats["cache_hits"] == 1


def test_options_are_checked_before_anything_loads(tiny_lm):
    with pytest.raises(UnknownNameError, match="saycan lm prior"):
        make_prior("saycan", lm="saycan")
    with pytest.raises(UnknownNameError, match="affordance"):
        make_prior("saycan", lm="hf", lm_options={"model_dir": tiny_lm}, affordance="oracle")
    with pytest.raises(ConfigError, match="lm_weight"):
        make_prior("saycan", lm_weight=-1.0)
    with pytest.raises(ConfigError, match="secret"):
        make_prior("saycan", lm="openai", lm_options={"base_url": "http://127.0.0.1:9/v1", "api_key": "sk-abcdefgh12"})
    with pytest.raises(ConfigError, match="unknown option"):
        make_prior("saycan", lm="hf", lm_options={"model_dir": tiny_lm, "temprature": 2.0})
    with pytest.raises(ConfigError, match="affordance_options"):
        make_prior("saycan", lm="hf", lm_options={"model_dir": tiny_lm}, affordance_options={"paht": "x"})


def test_lm_fallback_leaves_the_affordance_alone(tiny_lm, t1_state, monkeypatch):
    p = _saycan(tiny_lm)
    obs = Observation(t1_state)

    def boom(*a, **k):
        raise RuntimeError("index out of range in self")

    monkeypatch.setattr(p.lm.model, "forward", boom)
    probs, u = p.distribution(obs, T1, ACTIONS)
    aff = p.affordances(obs, [a.text for a in ACTIONS])
    np.testing.assert_allclose(probs, aff / aff.sum())  # not uniform: the affordance alone
    usage = p.usage()
    assert usage["lm_fallbacks"] == 1 and usage["fallbacks"] == 1
    assert usage["fallback_reasons"] == {"lm_model_error": 1}
    assert p.lm.stats["fallback_reasons"] == {"model_error": 1}
    p.distribution(obs, T1, ACTIONS)  # never cached: asked again
    assert p.lm.stats["backend_calls"] == 2 and p.usage()["lm_fallbacks"] == 2
    strict = _saycan(tiny_lm, strict=True)
    monkeypatch.setattr(strict.lm.model, "forward", boom)
    with pytest.raises(BackendFallbackError, match="lm_model_error"):
        strict.distribution(obs, T1, ACTIONS)


def test_learned_affordance(tiny_lm, t1_state):
    p = _saycan(tiny_lm, affordance="learned")
    obs = Observation(t1_state)
    probs, _ = p.distribution(obs, T1, ACTIONS)
    learned, _ = make_prior("learned", mix=0.0).distribution(obs, T1, ACTIONS)
    lm, _ = p.lm.distribution(obs, T1, ACTIONS)
    np.testing.assert_allclose(probs, lm * learned / (lm * learned).sum(), rtol=1e-9)
    assert p.info()["affordance"]["name"] == "learned" and p.stats["fallbacks"] == 0
    # the learned prior reads the instruction's goal: another task, another answer (not the cache's)
    other, _ = p.distribution(obs, get_task("T4"), ACTIONS)
    assert not np.allclose(other, probs)
