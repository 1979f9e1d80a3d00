"""The symbolic domain: every precondition rule, the effects, purity, and the fact round trip."""

import numpy as np
import pytest

from uamcts.domain import rules as D
from uamcts.domain.initial import sample_initial
from uamcts.domain.outcome import Violation
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.tasks import TASKS
from uamcts.domain.vocabulary import ACTIONS, FACT_INDEX, NUM_ACTIONS, NUM_FACTS, action


def F(*keys):
    facts = np.zeros(NUM_FACTS, dtype=bool)
    for k in keys:
        facts[FACT_INDEX[k]] = True
    return facts


def true_keys(facts):
    return set(State(facts, np.zeros(NUM_FEATURES)).true_facts())


def ok(facts, name):
    nxt, violation, detail = D.apply(facts, name)
    assert violation is None, detail
    return nxt


def fails(facts, name, reason):
    nxt, violation, detail = D.apply(facts, name)
    assert violation is Violation.PRECONDITION
    assert reason in detail, detail
    assert np.array_equal(nxt, facts)
    assert D.precondition_failure(facts, name) == detail
    assert not D.applicable(facts)[action(name).index]
    return detail


# ---------------------------------------------------------------- navigate


def test_navigate_from_anywhere_and_at_is_exclusive():
    s = ok(F("at(sink)", "holding(mug)"), "navigate(fridge)")
    assert true_keys(s) == {"at(fridge)", "holding(mug)"}
    s = ok(F(), "navigate(stove)")  # from no station
    assert true_keys(s) == {"at(stove)"}


def test_navigate_to_the_current_station_is_a_noop():
    f = F("at(sink)")
    nxt, violation, detail = D.apply(f, "navigate(sink)")
    assert violation is None and "already at" in detail and np.array_equal(nxt, f)
    assert D.applicable(f)[action("navigate(sink)").index]
    assert not D.applicable(f, useful=True)[action("navigate(sink)").index]


# ---------------------------------------------------------------- pickup


def test_pickup_needs_an_empty_hand():
    fails(F("at(sink)", "holding(knife)", "on(mug,counter_sink)"), "pickup(mug)", "hand not empty")


def test_pickup_needs_the_station():
    fails(F("at(fridge)", "on(mug,counter_sink)"), "pickup(mug)", "not at the sink station")


def test_pickup_needs_an_open_container():
    fails(F("at(cabinet)", "in(mug,cabinet)"), "pickup(mug)", "cabinet is closed")
    s = ok(F("at(cabinet)", "in(mug,cabinet)", "open(cabinet)"), "pickup(mug)")
    assert true_keys(s) == {"at(cabinet)", "holding(mug)", "open(cabinet)"}


def test_pickup_from_a_non_openable_container_needs_no_door():
    s = ok(F("at(sink)", "in(mug,sink_basin)"), "pickup(mug)")
    assert "holding(mug)" in true_keys(s)


def test_a_slice_does_not_exist_before_its_loaf_is_sliced():
    fails(F("at(fridge)", "on(bread,counter_fridge)"), "pickup(bread_slice)", "does not exist")


# ---------------------------------------------------------------- put


def test_put_needs_something_in_hand():
    fails(F("at(sink)"), "put(counter_sink)", "hand is empty")


def test_put_needs_the_station():
    fails(F("at(sink)", "holding(mug)"), "put(dining_table)", "not at the dining_table station")


def test_put_needs_an_open_container():
    fails(F("at(fridge)", "holding(apple)"), "put(fridge)", "fridge is closed")
    s = ok(F("at(fridge)", "holding(apple)", "open(fridge)"), "put(fridge)")
    assert true_keys(s) == {"at(fridge)", "in(apple,fridge)", "open(fridge)"}


def test_put_refuses_a_full_receptacle():
    assert D.CAPACITY["microwave"] == 1
    f = F("at(microwave)", "holding(mug)", "open(microwave)", "in(bowl,microwave)")
    fails(f, "put(microwave)", "microwave is full")
    f = F("at(sink)", "holding(mug)", "in(bowl,sink_basin)", "in(cup,sink_basin)")
    fails(f, "put(sink_basin)", "sink_basin is full")


def test_put_on_a_surface_gives_an_on_fact():
    s = ok(F("at(stove)", "holding(pan)"), "put(burner_left)")
    assert true_keys(s) == {"at(stove)", "on(pan,burner_left)"}


# ---------------------------------------------------------------- open / close


def test_open_while_holding_is_a_precondition_violation():
    fails(F("at(fridge)", "holding(mug)"), "open(fridge)", "hand not empty")


def test_open_needs_the_station_and_a_closed_door():
    fails(F("at(sink)"), "open(fridge)", "not at the fridge station")
    fails(F("at(fridge)", "open(fridge)"), "open(fridge)", "already open")
    assert "open(fridge)" in true_keys(ok(F("at(fridge)"), "open(fridge)"))


def test_a_running_microwave_cannot_be_opened():
    fails(F("at(microwave)", "is_on(microwave)"), "open(microwave)", "microwave is running")


def test_close_needs_empty_hand_station_and_an_open_door():
    fails(F("at(drawer)", "open(drawer)", "holding(knife)"), "close(drawer)", "hand not empty")
    fails(F("at(sink)", "open(drawer)"), "close(drawer)", "not at the drawer station")
    fails(F("at(drawer)"), "close(drawer)", "already closed")
    assert "open(drawer)" not in true_keys(ok(F("at(drawer)", "open(drawer)"), "close(drawer)"))


# ---------------------------------------------------------------- toggles


def test_toggle_needs_empty_hand_and_station():
    fails(F("at(sink)", "holding(mug)"), "toggle_on(faucet)", "hand not empty")
    fails(F("at(stove)"), "toggle_on(faucet)", "not at the sink station")
    fails(F("at(sink)", "is_on(faucet)", "holding(mug)"), "toggle_off(faucet)", "hand not empty")
    fails(F("at(stove)", "is_on(faucet)"), "toggle_off(faucet)", "not at the sink station")


def test_toggle_must_change_the_state():
    fails(F("at(sink)", "is_on(faucet)"), "toggle_on(faucet)", "already on")
    fails(F("at(sink)"), "toggle_off(faucet)", "already off")


def test_the_microwave_only_starts_with_its_door_closed():
    fails(F("at(microwave)", "open(microwave)"), "toggle_on(microwave)", "door is open")


def test_faucet_cleans_cleanable_objects_in_the_basin():
    f = F("at(sink)", "in(mug,sink_basin)", "in(sponge,sink_basin)", "on(cup,counter_sink)")
    s = true_keys(ok(f, "toggle_on(faucet)"))
    assert {"is_on(faucet)", "clean(mug)"} <= s
    assert "clean(cup)" not in s  # on the counter, not in the basin


def test_putting_into_a_running_basin_cleans():
    s = true_keys(ok(F("at(sink)", "holding(knife)", "is_on(faucet)"), "put(sink_basin)"))
    assert {"in(knife,sink_basin)", "clean(knife)"} <= s
    s = true_keys(ok(F("at(sink)", "holding(knife)"), "put(sink_basin)"))
    assert "clean(knife)" not in s


def test_microwave_heats_what_is_inside_when_switched_on():
    f = F("at(microwave)", "in(mug,microwave)", "cold(cup)", "on(cup,counter_microwave)")
    s = true_keys(ok(f, "toggle_on(microwave)"))
    assert {"is_on(microwave)", "hot(mug)", "cold(cup)"} <= s and "hot(cup)" not in s
    s = true_keys(ok(F("at(microwave)", "in(apple,microwave)", "cold(apple)"), "toggle_on(microwave)"))
    assert "hot(apple)" in s and "cold(apple)" not in s


def test_burner_heats_what_is_on_it():
    s = true_keys(ok(F("at(stove)", "on(apple,burner_left)"), "toggle_on(burner_left)"))
    assert "hot(apple)" in s
    s = true_keys(ok(F("at(stove)", "on(apple,burner_left)"), "toggle_on(burner_right)"))
    assert "hot(apple)" not in s
    s = true_keys(ok(F("at(stove)", "holding(bread)", "is_on(burner_right)"), "put(burner_right)"))
    assert "hot(bread)" in s
    s = true_keys(ok(F("at(stove)", "on(pan,burner_left)"), "toggle_on(burner_left)"))
    assert not any(k.startswith("hot(") for k in s)  # the pan is not heatable


def test_closing_the_fridge_cools_what_is_inside():
    f = F("at(fridge)", "open(fridge)", "in(apple,fridge)", "hot(apple)", "in(mug,fridge)")
    s = true_keys(ok(f, "close(fridge)"))
    assert "cold(apple)" in s and "hot(apple)" not in s and "open(fridge)" not in s
    assert not any(k.startswith("cold(mug") for k in s)


# ---------------------------------------------------------------- slice


def test_slice_needs_a_knife_in_hand():
    fails(F("at(fridge)", "on(bread,counter_fridge)"), "slice(bread)", "not holding a knife")
    fails(F("at(fridge)", "on(bread,counter_fridge)", "holding(mug)"), "slice(bread)", "not holding a knife")


def test_slice_needs_the_station():
    fails(F("at(sink)", "holding(knife)", "on(bread,counter_fridge)"), "slice(bread)", "not at the fridge")


def test_slice_needs_a_surface():
    f = F("at(fridge)", "holding(knife)", "in(bread,fridge)", "open(fridge)")
    fails(f, "slice(bread)", "not on a surface")


def test_slice_only_once():
    f = F("at(fridge)", "holding(knife)", "on(bread,counter_fridge)", "sliced(bread)",
          "on(bread_slice,counter_fridge)")
    fails(f, "slice(bread)", "already sliced")


def test_slice_needs_room_for_the_slice():
    f = F("at(stove)", "holding(knife)", "on(bread,burner_left)")
    fails(f, "slice(bread)", "no room for the slice")


def test_slice_creates_the_slice_beside_the_loaf_with_its_temperature():
    f = F("at(fridge)", "holding(knife)", "on(bread,counter_fridge)", "cold(bread)")
    s = true_keys(ok(f, "slice(bread)"))
    assert {"sliced(bread)", "on(bread_slice,counter_fridge)", "cold(bread_slice)", "holding(knife)"} <= s
    assert "on(bread,counter_fridge)" in s


# ---------------------------------------------------------------- API


def test_apply_is_pure_and_accepts_index_name_and_action():
    f = F("at(cabinet)", "open(cabinet)", "in(mug,cabinet)")
    before = f.copy()
    a = action("pickup(mug)")
    r1, r2, r3 = (D.apply(f, x)[0] for x in (a, a.index, a.name))
    assert np.array_equal(f, before)
    assert np.array_equal(r1, r2) and np.array_equal(r2, r3)
    r1[0] = not r1[0]
    assert np.array_equal(f, before)
    failed, _, _ = D.apply(f, "put(fridge)")  # a copy, even on failure
    assert failed is not f


def test_unknown_action_name():
    from uamcts.errors import UnknownNameError

    with pytest.raises(UnknownNameError):
        D.apply(F("at(sink)"), "dance(sink)")


def test_step_state_keeps_features():
    feats = np.arange(NUM_FEATURES, dtype=np.float32)
    st = State(F("at(sink)"), feats)
    nxt, violation, _ = D.step_state(st, "navigate(fridge)")
    assert violation is None and nxt.holds("at", "fridge")
    assert np.array_equal(nxt.features, feats)
    same, violation, _ = D.step_state(st, "open(fridge)")
    assert violation is Violation.PRECONDITION and same is st


def _random_walk_states(n_steps=60, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for task in TASKS:
        facts = sample_initial(task, "galley", rng).facts()
        for _ in range(n_steps):
            out.append(facts)
            mask = D.applicable(facts, useful=True)
            facts = D.apply(facts, int(rng.choice(np.flatnonzero(mask))))[0]
    return out


def test_applicable_agrees_with_apply_and_compact_round_trips():
    for facts in _random_walk_states():
        assert np.array_equal(D.to_facts(D.to_compact(facts)), facts)
        mask = D.applicable(facts)
        for i in range(NUM_ACTIONS):
            _, violation, _ = D.apply(facts, i)
            assert (violation is None) == mask[i], ACTIONS[i].name
        succ = {i for i, _ in D.successors(D.to_compact(facts))}
        assert succ == set(np.flatnonzero(D.applicable(facts, useful=True)))


def test_run_plan_raises_on_a_violation():
    with pytest.raises(D.PlanError, match="step 1 open"):
        D.run_plan(F("at(sink)", "holding(mug)"), ["navigate(fridge)", "open(fridge)"])
