"""Priors: the base contract, uniform, and the openai adapter against a loopback server."""

from __future__ import annotations

import base64
import io

import numpy as np
import pytest

from uamcts.errors import ConfigError, UnknownNameError
from uamcts.models import Observation, make_prior
from uamcts.models.priors import LABELS, PRIOR_NAMES, build_prior_prompt
from uamcts.domain.vocabulary import ACTIONS, action

FEW = [action(n) for n in ("navigate(cabinet)", "open(cabinet)", "pickup(mug)", "open(microwave)",
                           "put(microwave)", "close(microwave)")]


def fast(**kw):
    return {"timeout": 2.0, "retries": 1, "backoff": 0.0, **kw}


def test_registry_names_and_unknown():
    assert PRIOR_NAMES == ("uniform", "embedding", "openai", "hf", "llamacpp", "learned", "saycan")
    with pytest.raises(UnknownNameError) as e:
        make_prior("gpt5")
    assert "uniform" in str(e.value)


def test_uniform(state, task):
    p = make_prior("uniform")
    probs, u = p.distribution(Observation(state), task, ACTIONS)
    assert probs.shape == (len(ACTIONS),) and np.allclose(probs, 1 / len(ACTIONS))
    assert u == pytest.approx(np.log(len(ACTIONS)))
    _, un = make_prior("uniform", entropy_unit="normalized").distribution(state, task, FEW)
    assert un == pytest.approx(1.0)
    with pytest.raises(ConfigError):
        p.distribution(state, task, [])


def test_prompt_lists_labelled_actions(state, task):
    text = build_prior_prompt(task.instruction, Observation(state).description, [a.text for a in FEW])
    assert "Task: put the mug in the microwave" in text and "Scene: The robot is at the sink." in text
    assert "C. pick up the mug" in text and "F. close the microwave" in text
    assert len(LABELS) >= len(ACTIONS)


def test_no_endpoint_no_network():
    with pytest.raises(ConfigError, match="base_url"):
        make_prior("openai", model="m")


# -- logprobs ------------------------------------------------------------------------------


def test_logprobs_letter_choice_renormalised_with_floor(fake_openai, state, task):
    lp = fake_openai.top_logprobs([(" C", 0.6), ("C", 0.1), ("B.", 0.2), ("The", 0.05), ("x", 0.01)])
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("C", logprobs=[lp]))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", mix=0.0, **fast())
    probs, u = p.distribution(Observation(state), task, FEW)
    assert probs.argmax() == 2 and probs.sum() == pytest.approx(1)
    floor = 0.005  # half the least likely listed alternative
    total = 0.7 + 0.2 + 4 * floor
    assert probs[2] == pytest.approx(0.7 / total) and probs[1] == pytest.approx(0.2 / total)
    assert probs[0] == pytest.approx(floor / total)
    assert p.stats["floored_labels"] == 4 and p.stats["fallbacks"] == 0
    req = fake_openai.requests[0][2]
    assert req["logprobs"] is True and req["top_logprobs"] == 20 and req["temperature"] == 0.0
    assert req["model"] == "m" and "C. pick up the mug" in req["messages"][1]["content"]
    assert 0 < u < np.log(len(FEW))
    # cached by state, task and action set
    p.distribution(Observation(state), task, FEW)
    assert len(fake_openai.requests) == 1 and p.stats["cache_hits"] == 1
    p.distribution(Observation(state), task, FEW[:5])
    assert len(fake_openai.requests) == 2


def test_mix_keeps_every_action_possible(fake_openai, state, task):
    lp = fake_openai.top_logprobs([("A", 0.999999)])
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("A", logprobs=[lp]))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", mix=0.05, floor=1e-12, **fast())
    probs, _ = p.distribution(state, task, FEW)
    assert probs.min() >= 0.05 / len(FEW) - 1e-12


def test_logprobs_label_at_a_later_position(fake_openai, state, task):
    first = fake_openai.top_logprobs([(" ", 0.9), ("\n", 0.1)])
    second = fake_openai.top_logprobs([("E", 0.8), ("D", 0.1)])
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(" E", logprobs=[first, second]))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", **fast())
    probs, _ = p.distribution(state, task, FEW)
    assert probs.argmax() == 4 and p.stats["fallbacks"] == 0


# -- sampling ------------------------------------------------------------------------------


def test_sampling_counts_matched_answers(fake_openai, state, task):
    answers = ["pick up the mug", "Pick up the mug.", "I would open the microwave now", "dance", "open the cabinet"]
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(answers))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", mode="sample", samples=5, mix=0.0,
                   embedder=False, **fast())
    probs, _ = p.distribution(state, task, FEW)
    np.testing.assert_allclose(probs, np.array([0, 1, 2, 1, 0, 0]) / 4)
    assert p.stats["unmatched"] == 1
    req = fake_openai.requests[0][2]
    assert req["n"] == 5 and req["temperature"] == 1.0 and "logprobs" not in req
    assert "- pick up the mug" in req["messages"][1]["content"]


def test_sampling_seed_loop_without_n(fake_openai, state, task):
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("open the microwave"))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", mode="sample", samples=3,
                   supports_n=False, seed=10, embedder=False, **fast())
    probs, _ = p.distribution(state, task, FEW)
    assert probs.argmax() == 3
    assert [r[2]["seed"] for r in fake_openai.requests] == [10, 11, 12]
    assert all("n" not in r[2] for r in fake_openai.requests)


# -- images --------------------------------------------------------------------------------


def test_image_goes_with_the_description(fake_openai, state, task):
    from PIL import Image

    lp = fake_openai.top_logprobs([("A", 0.9)])
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("A", logprobs=[lp]))]
    rgb = np.random.default_rng(0).integers(0, 255, (8, 10, 3), dtype=np.uint8)
    p = make_prior("openai", base_url=fake_openai.url, model="m", vision=True, **fast())
    assert p.accepts_images
    p.distribution(Observation(state, rgb=rgb), task, FEW)
    content = fake_openai.requests[0][2]["messages"][1]["content"]
    assert content[0]["type"] == "text" and "Scene: The robot is at the sink." in content[0]["text"]
    url = content[1]["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1]))))
    np.testing.assert_array_equal(img, rgb)
    assert p.stats["images_sent"] == 1
    text_only = make_prior("openai", base_url=fake_openai.url, model="m", **fast())
    text_only.distribution(Observation(state, rgb=rgb), task, FEW)
    assert isinstance(fake_openai.requests[-1][2]["messages"][1]["content"], str)


# -- faults --------------------------------------------------------------------------------


def _assert_fallback(p, probs, u, reason, n=len(FEW)):
    assert np.allclose(probs, 1 / n)
    assert u == pytest.approx(np.log(n))
    assert p.stats["fallbacks"] >= 1 and p.stats["fallback_reasons"].get(reason, 0) >= 1, p.stats


def test_server_down_falls_back(dead_url, state, task):
    p = make_prior("openai", base_url=dead_url, model="m", **fast())
    probs, u = p.distribution(state, task, FEW)
    _assert_fallback(p, probs, u, "connection")


@pytest.mark.parametrize(
    "reply, reason",
    [
        ({"status": 500, "body": {"error": "boom"}}, "http_5xx"),
        ({"status": 429, "body": {"error": "rate"}, "headers": {"Retry-After": "0"}}, "http_429"),
        ({"body": b"{not json"}, "bad_json"),
        ({"body": {"choices": [{"message": {"content": "A"}}]}}, "no_logprobs"),
        ({"body": {"error": {"message": "model not found"}}}, "api_error"),
        ({"delay": 1.0, "body": {}}, "timeout"),
        ({"body": {"choices": ["not an object"]}}, "malformed"),
        ({"body": {"choices": [{"message": {"content": "A"}, "logprobs": {"content": [{"top_logprobs": [
            {"token": "A"}, "junk", {"token": "B", "logprob": "nan?"}]}]}}]}}, "no_label"),
    ],
)
def test_faults_end_in_counted_fallback(fake_openai, state, task, reply, reason):
    fake_openai.replies = [fake_openai.Reply(**reply)]
    # max_failures=0: no circuit breaker (a transport failure would open it), to see that
    p = make_prior("openai", base_url=fake_openai.url, model="m", max_failures=0, **fast(timeout=0.3))
    probs, u = p.distribution(state, task, FEW)
    _assert_fallback(p, probs, u, reason)
    # fallbacks are not cached: the next call asks again
    n = len(fake_openai.requests)
    p.distribution(state, task, FEW)
    assert len(fake_openai.requests) > n


def test_refusal_and_no_label(fake_openai, state, task):
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("x", refusal="I can't"))]
    p = make_prior("openai", base_url=fake_openai.url, model="m", **fast())
    _assert_fallback(p, *p.distribution(state, task, FEW), "refusal")
    lp = fake_openai.top_logprobs([("The", 0.5), ("I", 0.3)])
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply("The", logprobs=[lp]))]
    _assert_fallback(p, *p.distribution(state, task, FEW[:5]), "no_label", n=5)
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(["no idea", "sorry"]))]
    s = make_prior("openai", base_url=fake_openai.url, model="m", mode="sample", samples=2, embedder=False, **fast())
    _assert_fallback(s, *s.distribution(state, task, FEW), "unmatched")


def test_circuit_breaker_stops_asking_a_dead_server(fake_openai, state, task, make_task):
    fake_openai.replies = [fake_openai.Reply({"e": 1}, status=500)]
    p = make_prior("openai", base_url=fake_openai.url, model="m", max_failures=2, cooldown_s=60, **fast(retries=0))
    for i in range(2):
        p.distribution(state, make_task(f"task {i}"), FEW)
    asked = len(fake_openai.requests)
    probs, u = p.distribution(state, make_task("task 3"), FEW)
    assert len(fake_openai.requests) == asked
    _assert_fallback(p, probs, u, "circuit_open")


def test_key_never_in_info_or_stats(fake_openai, monkeypatch, state, task):
    secret = "sk-prior-secret-42"
    monkeypatch.setenv("UAMCTS_PRIOR_KEY", secret)
    fake_openai.replies = [fake_openai.Reply({"e": 1}, status=500)]
    p = make_prior("openai", base_url=fake_openai.url, model="m", api_key_env="UAMCTS_PRIOR_KEY", **fast())
    p.distribution(state, task, FEW)
    assert fake_openai.requests[0][1]["Authorization"] == f"Bearer {secret}"
    for text in (repr(p), str(p.info()), str(p.stats)):
        assert secret not in text
