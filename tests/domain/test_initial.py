"""The symbolic initial-condition sampler."""

import numpy as np
import pytest

from uamcts.errors import UnknownNameError
from uamcts.domain import rules as D
from uamcts.domain.initial import START_PLACES, layout_names, sample_initial
from uamcts.domain.state import State
from uamcts.domain.tasks import TASKS, get_task, training_tasks
from uamcts.domain.vocabulary import OBJECTS, object_spec, receptacle_spec


def _all_samples():
    for layout in layout_names():
        for task in TASKS + tuple(training_tasks(20, seed=0)):
            for seed in range(3):
                yield task, sample_initial(task, layout, np.random.default_rng(seed))


def test_layouts():
    assert {"galley", "l_shape", "island"} <= set(layout_names())
    with pytest.raises(UnknownNameError, match="galley"):
        sample_initial(get_task("T1"), "moon_base", np.random.default_rng(0))


def test_deterministic_given_the_rng():
    for task in TASKS:
        a = sample_initial(task, "galley", np.random.default_rng(7))
        b = sample_initial(task, "galley", np.random.default_rng(7))
        assert a == b and np.array_equal(a.facts(), b.facts())
    draws = {sample_initial(get_task("T1"), "galley", np.random.default_rng(s)) for s in range(10)}
    assert len(draws) > 1


def test_capacities_slices_and_sensible_places():
    for task, ic in _all_samples():
        placed = ic.placement
        for r, cap in D.CAPACITY.items():
            assert len(ic.contents(r)) <= cap, (task.id, r, ic.contents(r))
        for o in OBJECTS:
            if o.slice_of:
                assert o.name not in placed  # slices never exist at the start
            else:
                assert o.name in placed
        constrained = task.scenario.start_places
        for o, r in placed.items():
            if o in constrained:
                assert r in constrained[o]
            else:
                assert r in START_PLACES[o] and r != "trash_can"
                assert r not in task.scenario.keep_free
        assert placed["pan"] not in ("microwave", "fridge", "drawer", "trash_can")
        assert placed["knife"] != "trash_can"


def test_scenarios_are_followed():
    for task, ic in _all_samples():
        sc = task.scenario
        if sc.robot_start:
            assert ic.robot_station in sc.robot_start
        for o in sc.dirty:
            assert o not in ic.clean or (o in ic.contents("sink_basin") and "faucet" in ic.on)
        assert set(ic.open) == set(sc.open) and set(ic.on) == set(sc.on)
    t1 = sample_initial(get_task("T1"), "galley", np.random.default_rng(0))
    assert t1.receptacle_of("mug") == "cabinet" and "mug" in t1.dirty
    assert t1.open == () and t1.on == ()
    assert t1.contents("microwave") == ()  # kept free for the mug
    t4 = sample_initial(get_task("T4"), "galley", np.random.default_rng(0))
    assert set(t4.open) == {"cabinet", "drawer", "microwave"} and "faucet" in t4.on


def test_facts_are_consistent_with_the_domain():
    for task, ic in _all_samples():
        facts = ic.facts()
        st = ic.state()
        assert isinstance(st, State) and np.array_equal(st.facts, facts)
        keys = set(st.true_facts())
        assert sum(k.startswith("at(") for k in keys) == 1
        assert not any(k.startswith("holding(") for k in keys)
        for o, r in ic.placements:
            locs = [k for k in keys if k.startswith(("in(", "on(")) and k[3:].split(",")[0] == o]
            assert len(locs) == 1
            spec = object_spec(o)
            if spec.coolable and r == "fridge":
                assert f"cold({o})" in keys
            app = receptacle_spec(r).appliance
            if spec.heatable and app in ic.on and app != "faucet":
                assert f"hot({o})" in keys
        assert np.array_equal(D.to_facts(D.to_compact(facts)), facts)
        assert ic.to_dict()["task_id"] == task.id
