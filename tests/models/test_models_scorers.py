"""Progress scorers: oracle (privileged, calibrated noise), openai adapter, calibration, VOC."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import ConfigError, UnknownNameError
from uamcts.models import Observation, make_scorer
from uamcts.models.scorers import SCORER_NAMES, TrajectoryCalibrator, calibrate_trajectory, mean_voc, voc
from uamcts.models.scorers.openai_scorer import parse_lenient, parse_strict
from uamcts.models.scorers.oracle import (
    DEFAULT_NOISE,
    SYNTHETIC_NOISE,
    TARGET_VOC,
    calibrate_noise,
    hidden_objects,
    relevant_objects,
    simulated_voc,
    synthetic_trajectories,
)
from uamcts.domain.state import State
from uamcts.domain.vocabulary import STATIONS


def test_registry():
    assert SCORER_NAMES[:3] == ("oracle", "openai", "hf")
    with pytest.raises(UnknownNameError):
        make_scorer("gpt4o")


# -- oracle ----------------------------------------------------------------------------------


def test_oracle_is_labelled_privileged(task, state):
    s = make_scorer("oracle")
    assert s.privileged and s.label == "oracle (privileged)"
    assert s.info()["privileged"] is True and s.info()["label"] == "oracle (privileged)"


def test_oracle_without_noise_is_checklist_progress(make_task, state):
    t = make_task(progress=lambda st: 0.25 if st.holds("at", "sink") else 0.75)
    s = make_scorer("oracle", noise=0.0)
    other = State.from_facts(["at(fridge)"])
    phi, u = s.score([Observation(state), other], t)
    np.testing.assert_allclose(phi, [0.25, 0.75])
    np.testing.assert_allclose(u, [0.0, 0.0])


def test_oracle_noise_is_deterministic_per_state_and_seed(task, state):
    a = make_scorer("oracle", cache_size=0)
    phi1, u1 = a.score([state, state], task)
    phi2, _ = make_scorer("oracle").score([state], task)
    assert phi1[0] == phi1[1] == phi2[0]
    phi3, _ = make_scorer("oracle", seed=1).score([state], task)
    assert phi3[0] != phi1[0]
    assert 0 <= phi1.min() and phi1.max() <= 1 and 0 < u1[0] <= 0.25


def test_oracle_noise_grows_when_relevant_objects_are_hidden(make_task):
    t = make_task("put the mug in the microwave")
    assert relevant_objects(t) == ("mug",)
    inside_closed = State.from_facts(["at(sink)", "in(mug,cabinet)"])
    inside_open = State.from_facts(["at(sink)", "in(mug,cabinet)", "open(cabinet)"])
    outside = State.from_facts(["at(sink)", "on(mug,dining_table)"])
    assert hidden_objects(inside_closed, ["mug"]) == ["mug"]
    assert hidden_objects(inside_open, ["mug"]) == [] == hidden_objects(outside, ["mug"])
    s = make_scorer("oracle", noise=0.1, hidden_gain=1.0)
    assert s.noise_sd(inside_closed, t) == pytest.approx(0.2)
    assert s.noise_sd(outside, t) == pytest.approx(0.1)
    _, u = s.score([inside_closed, outside], t)
    assert u[0] > u[1] > 0
    _, ue = make_scorer("oracle", noise=0.1, uncertainty="entropy").score([inside_closed, outside], t)
    assert np.log(11) >= ue[0] > ue[1] > 0


def test_relevant_objects_sources(make_task):
    assert relevant_objects(make_task("x", relevant=("apple", "knife"))) == ("apple", "knife")
    with pytest.raises(ConfigError):
        relevant_objects(make_task("x", relevant=("unicorn",)))

    class WithGoal:
        instruction = "whatever"
        goal = ["in(bread_slice,fridge)", "not open(fridge)"]

    assert relevant_objects(WithGoal()) == ("bread_slice",)
    assert relevant_objects(make_task("Store a slice of the bread loaf in the fridge")) == ("bread",)


def test_oracle_reads_real_tasks():
    tasks = pytest.importorskip("uamcts.domain.tasks")
    t = tasks.TASKS[0]
    objs = relevant_objects(t)
    assert objs and all(isinstance(o, str) for o in objs)
    s = make_scorer("oracle", noise=0.0)
    phi, _ = s.score([State.from_facts(["at(sink)"])], t)
    assert phi[0] == pytest.approx(t.checklist_progress(State.from_facts(["at(sink)"])))


def test_oracle_needs_checklist_progress(state):
    class Bare:
        instruction = "x"

    with pytest.raises(ConfigError):
        make_scorer("oracle").score([state], Bare())


def test_oracle_out_of_range_progress_is_a_counted_fallback(make_task, state):
    s = make_scorer("oracle")
    phi, u = s.score([state], make_task(progress=lambda st: 1.5))
    assert phi[0] == 0.5 and u[0] == 0.25 and s.stats["fallbacks"] == 1


def _states_along(progress: np.ndarray) -> list[State]:
    """Distinct states (distinct fact keys) for the steps of one trajectory."""
    names = [s.name for s in STATIONS]
    out = []
    for i in range(len(progress)):
        facts = [f"at({names[i % len(names)]})"] + [f"hot({o})" for o, bit in
                                                   zip(("mug", "apple", "bowl", "cup", "bread"), format(i // 8, "05b")) if bit == "1"]
        out.append(State.from_facts(facts))
    return out


def test_default_strength_gives_a_vlm_like_voc(make_task):
    """The oracle itself, through score(), on synthetic monotone trajectories: VOC about 0.54."""
    rng = np.random.default_rng(3)
    vocs = []
    for j, p in enumerate(synthetic_trajectories(150, rng=rng)):
        states = _states_along(p)
        table = {st.key: v for st, v in zip(states, p)}
        t = make_task(f"synthetic task {j}", progress=lambda st, table=table: table[st.key], relevant=())
        phi, _ = make_scorer("oracle", noise=SYNTHETIC_NOISE).score(states, t)
        vocs.append(voc(phi))
    measured = float(np.mean(vocs))
    assert 0.4 <= measured <= 0.7, measured
    # a clean oracle is perfectly ordered up to ties; a stronger noise orders worse
    assert simulated_voc(0.0, synthetic_trajectories(50)) > 0.9
    assert simulated_voc(1.0, synthetic_trajectories(200)) < simulated_voc(SYNTHETIC_NOISE, synthetic_trajectories(200))


def test_calibrate_noise_recovers_the_target():
    trs = synthetic_trajectories(300)
    sd = calibrate_noise(trs, TARGET_VOC, iters=12)
    assert abs(sd - SYNTHETIC_NOISE) < 0.08
    assert abs(simulated_voc(sd, trs) - TARGET_VOC) < 0.03


# -- calibration and VOC ---------------------------------------------------------------------


def test_isotonic_calibration_per_trajectory():
    raw = [0.1, 0.4, 0.2, 0.5, 1.3, 0.9]
    cal = calibrate_trajectory(raw)
    assert np.all(np.diff(cal) >= 0) and cal.min() >= 0 and cal.max() <= 1
    np.testing.assert_allclose(cal[:4], [0.1, 0.3, 0.3, 0.5])
    assert voc(cal) >= voc(raw)
    c = TrajectoryCalibrator()
    outs = [c.add(v) for v in raw]
    assert outs[0] == pytest.approx(0.1) and len(c) == 6
    np.testing.assert_allclose(c.values(), cal)
    w = calibrate_trajectory([0.0, 1.0, 0.0], weights=[1, 1, 100])
    assert w[1] < 0.05


def test_voc():
    assert voc([0.1, 0.2, 0.3]) == pytest.approx(1.0)
    assert voc([0.3, 0.2, 0.1]) == pytest.approx(-1.0)
    assert voc([0.5, 0.5, 0.5]) == 0.0 and voc([1.0]) == 0.0
    assert voc([0.1, 0.3, 0.2], times=[0, 2, 1]) == pytest.approx(1.0)
    assert mean_voc([[0, 1], [1, 0]]) == 0.0


# -- openai scorer -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, strict, lenient",
    [
        ('{"progress": 0.4}', 0.4, 0.4),
        ('```json\n{"progress": 1}\n```', 1.0, 1.0),
        ('{"progress": 40}', None, 0.4),
        ("Progress: 70%", None, 0.7),
        ("I think about 0.3 of it is done", None, 0.3),
        ('{"progress": "0.6"}', None, 0.6),
        ("somewhere between 0.2 and 0.4", None, None),
        ("no idea", None, None),
        ('{"progress": -0.2}', None, None),
        ('{ "progress": 1.382 }', None, None),
        ("[0.5]", None, 0.5),
    ],
)
def test_parsers(text, strict, lenient):
    assert parse_strict(text) == (pytest.approx(strict) if strict is not None else None)
    got = parse_lenient(text)
    assert got == (pytest.approx(lenient) if lenient is not None else None)


def fast(**kw):
    return {"timeout": 2.0, "retries": 1, "backoff": 0.0, **kw}


def test_openai_scorer_samples_mean_and_variance(fake_openai, state, task):
    answers = ['{"progress": 0.2}', '{"progress": 0.4}', "progress: 60%", "garbage"]
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(answers))]
    s = make_scorer("openai", base_url=fake_openai.url, model="gpt-4o", samples=4, vision=False, **fast())
    phi, u = s.score([Observation(state)], task)
    assert phi[0] == pytest.approx(0.4) and u[0] == pytest.approx(np.var([0.2, 0.4, 0.6]))
    assert s.stats["parsed_strict"] == 2 and s.stats["parsed_regex"] == 1 and s.stats["unparsed"] == 1
    req = fake_openai.requests[0][2]
    assert req["n"] == 4 and req["response_format"]["type"] == "json_schema"
    assert req["response_format"]["json_schema"]["schema"]["required"] == ["progress"]
    assert "Task: put the mug in the microwave" in req["messages"][1]["content"]
    s.score([Observation(state)], task)
    assert len(fake_openai.requests) == 1  # cached


def test_openai_scorer_entropy_json_object_and_seed_loop(fake_openai, state, task):
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply('{"progress": 0.5}'))]
    s = make_scorer("openai", base_url=fake_openai.url, model="m", samples=3, supports_n=False,
                    response_format="json_object", uncertainty="entropy", **fast())
    phi, u = s.score([state], task)
    assert phi[0] == 0.5 and u[0] == 0.0
    assert [r[2]["seed"] for r in fake_openai.requests] == [0, 1, 2]
    assert fake_openai.requests[0][2]["response_format"] == {"type": "json_object"}
    none = make_scorer("openai", base_url=fake_openai.url, model="m", samples=1, response_format="none", **fast())
    none.score([state], task)
    assert "response_format" not in fake_openai.requests[-1][2]


def test_openai_scorer_sends_the_frame(fake_openai, state, task):
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(['{"progress": 0.1}'] * 2))]
    rgb = np.full((6, 6, 3), 200, np.uint8)
    s = make_scorer("openai", base_url=fake_openai.url, model="m", samples=2, **fast())
    s.score([Observation(state, rgb=rgb)], task)
    content = fake_openai.requests[0][2]["messages"][1]["content"]
    assert content[1]["image_url"]["url"].startswith("data:image/png;base64,")
    assert "Scene:" in content[0]["text"] and s.stats["images_sent"] == 1


def test_openai_scorer_batch_runs_concurrently_and_in_order(fake_openai, task):
    def handler(payload, headers):
        text = payload["messages"][1]["content"]
        v = 0.9 if "at the fridge" in text else 0.1
        return fake_openai.Reply(fake_openai.chat_reply([f'{{"progress": {v}}}'] * payload.get("n", 1)), delay=0.05)

    fake_openai.handler = handler
    s = make_scorer("openai", base_url=fake_openai.url, model="m", samples=2, **fast())
    obs = [State.from_facts([f"at({n})"]) for n in ("fridge", "sink", "fridge", "stove")]
    phi, _ = s.score(obs, task)
    np.testing.assert_allclose(phi, [0.9, 0.1, 0.9, 0.1])


@pytest.mark.parametrize(
    "reply, reason",
    [
        ({"status": 500, "body": {}}, "http_5xx"),
        ({"status": 429, "body": {}, "headers": {"Retry-After": "0"}}, "http_429"),
        ({"body": b"<<garbage>>"}, "bad_json"),
        ({"delay": 1.0, "body": {}}, "timeout"),
        ({"body": {"choices": ["not an object"]}}, "malformed"),
    ],
)
def test_openai_scorer_faults(fake_openai, state, task, reply, reason):
    fake_openai.replies = [fake_openai.Reply(**reply)]
    s = make_scorer("openai", base_url=fake_openai.url, model="m", samples=2, **fast(timeout=0.3))
    phi, u = s.score([state, State.from_facts(["at(fridge)"])], task)
    np.testing.assert_allclose(phi, 0.5)
    np.testing.assert_allclose(u, 0.25)
    reasons = s.stats["fallback_reasons"]
    assert s.stats["fallbacks"] == 2 and reasons[reason] >= 1
    # a transport failure opens the breaker at once: an observation not yet sent is not sent
    assert set(reasons) <= {reason, "circuit_open"}, reasons


def test_openai_scorer_unparsable_refused_and_down(fake_openai, dead_url, state, task):
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(["maybe", "dunno"]))]
    s = make_scorer("openai", base_url=fake_openai.url, model="m", samples=2, **fast())
    s.score([state], task)
    assert s.stats["fallback_reasons"] == {"unparsed": 1}
    fake_openai.replies = [fake_openai.Reply(fake_openai.chat_reply(["x"], refusal="no"))]
    s2 = make_scorer("openai", base_url=fake_openai.url, model="m", samples=1, **fast())
    s2.score([state], task)
    assert s2.stats["refusals"] == 1 and s2.stats["fallbacks"] == 1
    d = make_scorer("openai", base_url=dead_url, model="m", **fast(), fallback_phi=0.0)
    phi, u = d.score([state], task)
    assert phi[0] == 0.0 and u[0] == 0.25 and d.stats["fallback_reasons"] == {"connection": 1}
    with pytest.raises(ConfigError):
        make_scorer("openai", model="m")


def test_default_noise_is_vlm_like_on_the_expert_trajectories():
    """The default oracle's VOC along T1-T5 expert trajectories lies in 0.4-0.7 (GVL: 0.54)."""
    from uamcts.models.quality import evaluate_models

    report = evaluate_models(priors=["uniform"], scorers=["oracle"], seeds=[0, 1, 2], layout="galley")
    assert DEFAULT_NOISE < SYNTHETIC_NOISE
    assert 0.4 <= report["scorers"]["oracle"]["voc"] <= 0.7
