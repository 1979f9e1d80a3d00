"""The object-state rules of ``sim/object_states.py``, through ``ObjectStates.update``.

Most tests drive the rules on a stand-in kitchen: it has exactly what the rules read (the
normalised fixture joints, the receptacle region boxes, the objects' positions, the grasped
object) and what they write (the indicator geoms' alpha), so each rule's condition is set to
just on or just off its threshold. The last tests run the burner rule in the physics kitchen
(the other rules' physics is covered in ``test_kitchen.py``).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from uamcts.sim.object_states import BUTTON_PRESSED, CONTROL_ON, ObjectStates
from uamcts.sim.predicates import OPEN_THRESHOLD
from uamcts.domain.vocabulary import OBJECTS

REGIONS = ("sink_basin", "microwave", "fridge", "burner_left", "burner_right", "dining_table")
FEATURES = ("faucet.control", "burner_left.control", "burner_right.control", "microwave.joint",
            "microwave.control", "fridge.joint")
INDICATORS = ("faucet", "burner_left", "burner_right", "microwave", "mug_dirt", "bread_cut", "tomato_cut")
FAR = np.array([50.0, 50.0, 50.0])  # outside every region


class StandInKitchen:
    """What the rules read and write, and nothing else: region boxes 1 m apart along x (half
    size 0.1 m, axis-aligned), object bodies numbered in vocabulary order."""

    def __init__(self):
        self.joints = {f: 0.0 for f in FEATURES}
        bodies = {o.name: i for i, o in enumerate(OBJECTS)}
        self.km = SimpleNamespace(
            objects={n: SimpleNamespace(body=b) for n, b in bodies.items()},
            indicators={n: i for i, n in enumerate(INDICATORS)},
        )
        self.data = SimpleNamespace(xpos=np.tile(FAR, (len(OBJECTS), 1)))
        self.model = SimpleNamespace(geom_rgba=np.full((len(INDICATORS), 4), 0.5))
        self.grasped = None
        self._centres = {r: np.array([float(i), 0.0, 1.0]) for i, r in enumerate(REGIONS)}

    def joint_normalised(self, feature: str) -> float:
        return self.joints[feature]

    def region_frame(self, receptacle: str):
        return self._centres[receptacle], np.eye(3), np.array([0.1, 0.1, 0.1])

    def put(self, obj: str, region: str | None) -> None:
        pos = FAR if region is None else self._centres[region] + np.array([0.03, -0.02, 0.01])
        self.data.xpos[self.km.objects[obj].body] = pos

    def alpha(self, indicator: str) -> float:
        return float(self.model.geom_rgba[self.km.indicators[indicator], 3])


@pytest.fixture
def k():
    return StandInKitchen()


@pytest.fixture
def st():
    return ObjectStates()


# -- the initial tables -------------------------------------------------------------------------

def test_fresh_states_list_every_capable_object_false_and_nothing_clean(st):
    assert st.hot == {o.name: False for o in OBJECTS if o.heatable}
    assert st.cold == {o.name: False for o in OBJECTS if o.coolable}
    assert st.sliced == {o.name: False for o in OBJECTS if o.sliceable}
    assert st.clean == {} and st.microwave_on is False
    assert "pan" not in st.hot and "mug" not in st.cold and "bread" in st.sliced


def test_copy_is_independent_of_the_original(st):
    st.hot["mug"] = True
    st.microwave_on = True
    c = st.copy()
    assert c == st
    c.hot["apple"] = True
    c.clean["mug"] = True
    c.sliced["bread"] = True
    c.cold["cup"] = True
    assert st.hot["apple"] is False and st.clean == {} and st.sliced["bread"] is False
    assert st.cold["cup"] is False


# -- hot on a burner ------------------------------------------------------------------------------

@pytest.mark.parametrize("burner", ["burner_left", "burner_right"])
def test_a_burner_that_is_on_heats_what_is_on_it(k, st, burner):
    k.put("mug", burner)
    k.joints[f"{burner}.control"] = CONTROL_ON + 0.01
    st.update(k)
    assert st.hot["mug"] is True
    assert k.alpha(burner) == pytest.approx(0.9)  # the glow shows it is on


@pytest.mark.parametrize("control", [0.0, 0.3, CONTROL_ON])
def test_a_burner_at_or_below_the_on_threshold_heats_nothing(k, st, control):
    k.put("mug", "burner_left")
    k.joints["burner_left.control"] = control
    for _ in range(5):
        st.update(k)
    assert st.hot["mug"] is False
    assert st.appliance_on(k, "burner_left") is False
    assert k.alpha("burner_left") == 0.0


def test_only_the_burner_that_is_on_heats(k, st):
    k.put("mug", "burner_left")
    k.put("bowl", "burner_right")
    k.joints["burner_right.control"] = 1.0
    st.update(k)
    assert st.hot["bowl"] is True and st.hot["mug"] is False
    assert k.alpha("burner_right") == pytest.approx(0.9) and k.alpha("burner_left") == 0.0


def test_heating_makes_a_cold_object_not_cold(k, st):
    st.cold["apple"] = True
    k.put("apple", "burner_left")
    k.joints["burner_left.control"] = 1.0
    k.joints["fridge.joint"] = 1.0  # the fridge open: it cools nothing
    st.update(k)
    assert st.hot["apple"] is True and st.cold["apple"] is False


def test_objects_that_cannot_heat_stay_out_of_the_hot_table(k, st):
    for obj, burner in (("pan", "burner_left"), ("tomato", "burner_right")):
        k.put(obj, burner)
    k.joints["burner_left.control"] = k.joints["burner_right.control"] = 1.0
    st.update(k)
    assert "pan" not in st.hot and "tomato" not in st.hot
    assert not any(st.hot.values())


def test_an_object_off_the_burner_is_not_heated(k, st):
    k.put("mug", "dining_table")
    k.joints["burner_left.control"] = 1.0
    st.update(k)
    assert st.hot["mug"] is False


def test_hot_stays_after_the_object_leaves_the_burner(k, st):
    k.put("mug", "burner_left")
    k.joints["burner_left.control"] = 1.0
    st.update(k)
    k.put("mug", "dining_table")
    k.joints["burner_left.control"] = 0.0
    st.update(k)
    assert st.hot["mug"] is True  # the rules make things hot; nothing here cools them


def test_the_held_object_is_left_alone(k, st):
    k.put("mug", "burner_left")
    k.put("apple", "burner_left")
    k.joints["burner_left.control"] = 1.0
    k.grasped = "mug"
    st.update(k)
    assert st.hot["mug"] is False and st.hot["apple"] is True


# -- cold in the fridge -----------------------------------------------------------------------

@pytest.mark.parametrize("door", [0.0, OPEN_THRESHOLD])
def test_a_closed_fridge_cools_and_unheats(k, st, door):
    st.hot["apple"] = True
    k.put("apple", "fridge")
    k.joints["fridge.joint"] = door
    st.update(k)
    assert st.cold["apple"] is True and st.hot["apple"] is False


def test_an_open_fridge_cools_nothing(k, st):
    k.put("apple", "fridge")
    k.joints["fridge.joint"] = OPEN_THRESHOLD + 0.01
    st.update(k)
    assert st.cold["apple"] is False


def test_a_fridge_cools_only_coolable_objects(k, st):
    k.put("mug", "fridge")  # heatable, not coolable
    st.hot["mug"] = True
    st.update(k)
    assert "mug" not in st.cold and st.hot["mug"] is True


# -- clean in the basin -----------------------------------------------------------------------

def test_the_running_faucet_cleans_what_is_in_the_basin(k, st):
    k.put("mug", "sink_basin")
    st.update(k)
    assert st.clean.get("mug", False) is False
    assert k.alpha("mug_dirt") == 1.0 and k.alpha("faucet") == 0.0
    k.joints["faucet.control"] = CONTROL_ON + 0.01
    st.update(k)
    assert st.clean["mug"] is True
    assert k.alpha("mug_dirt") == 0.0 and k.alpha("faucet") == pytest.approx(0.6)


def test_the_faucet_at_the_threshold_is_off(k, st):
    k.put("mug", "sink_basin")
    k.joints["faucet.control"] = CONTROL_ON
    st.update(k)
    assert "mug" not in st.clean


def test_water_cleans_neither_what_is_elsewhere_nor_what_cannot_be_cleaned(k, st):
    k.put("sponge", "sink_basin")
    k.put("mug", "dining_table")
    k.put("cup", "burner_left")
    k.joints["faucet.control"] = 1.0
    st.update(k)
    assert st.clean == {}


def test_water_neither_heats_nor_cools(k, st):
    k.put("apple", "sink_basin")
    k.joints["faucet.control"] = 1.0
    k.joints["fridge.joint"] = 1.0
    st.update(k)
    assert st.clean["apple"] is True and st.hot["apple"] is False and st.cold["apple"] is False


# -- the microwave's latch ----------------------------------------------------------------------

def press(k, st, updates_held: int = 3):
    k.joints["microwave.control"] = 1.0
    for _ in range(updates_held):
        st.update(k)
    k.joints["microwave.control"] = 0.0
    st.update(k)


def test_a_press_with_the_door_closed_latches_it_on_and_the_next_press_off(k, st):
    press(k, st, updates_held=5)  # held in: one toggle, not one per update
    assert st.microwave_on is True and st.appliance_on(k, "microwave") is True
    assert k.alpha("microwave") == 1.0
    st.update(k)
    assert st.microwave_on is True  # latched: it runs on after the button is let go
    press(k, st)
    assert st.microwave_on is False and k.alpha("microwave") == 0.0


def test_the_button_counts_only_beyond_its_pressed_fraction(k, st):
    k.joints["microwave.control"] = BUTTON_PRESSED
    st.update(k)
    assert st.microwave_on is False
    k.joints["microwave.control"] = BUTTON_PRESSED + 0.01
    st.update(k)
    assert st.microwave_on is True


def test_opening_the_door_stops_it_and_a_press_will_not_start_it_open(k, st):
    press(k, st)
    assert st.microwave_on
    k.joints["microwave.joint"] = OPEN_THRESHOLD + 0.01
    st.update(k)
    assert st.microwave_on is False
    press(k, st)
    assert st.microwave_on is False
    k.joints["microwave.joint"] = 0.0
    st.update(k)
    assert st.microwave_on is False  # closing the door does not restart it


def test_the_microwave_heats_only_while_it_runs(k, st):
    k.put("apple", "microwave")
    st.cold["apple"] = True
    k.joints["fridge.joint"] = 1.0
    st.update(k)
    assert st.hot["apple"] is False  # in the microwave, not running
    press(k, st)
    assert st.hot["apple"] is True and st.cold["apple"] is False


def test_the_microwave_knob_is_its_latch_not_a_joint_value(k, st):
    k.joints["microwave.control"] = 0.0
    st.microwave_on = True
    assert st.appliance_on(k, "microwave") is True
    st.microwave_on = False
    k.joints["faucet.control"] = 0.9
    assert st.appliance_on(k, "faucet") is True


# -- what the model shows -----------------------------------------------------------------------

def test_cut_markers_show_what_is_sliced(k, st):
    st.update(k)
    assert k.alpha("bread_cut") == 0.0 and k.alpha("tomato_cut") == 0.0
    st.sliced["tomato"] = True
    st.update(k)
    assert k.alpha("tomato_cut") == 1.0 and k.alpha("bread_cut") == 0.0


# -- the burner rule in physics -------------------------------------------------------------------

@pytest.fixture(scope="module")
def stove_kitchen():
    from uamcts.sim.kitchen import Kitchen, KitchenConfig, Placement

    k = Kitchen(KitchenConfig())
    k.reset(Placement("stove", {"apple": "burner_left", "mug": "counter_sink"}), seed=0)
    return k, k.snapshot()


@pytest.fixture
def stove(stove_kitchen):
    k, snap = stove_kitchen
    k.restore(snap)
    yield k
    k.restore(snap)


def _knob(k, burner: str, fraction: float) -> None:
    j = k.km.joints[f"{burner}.control"]
    k.data.qpos[j.qpos] = fraction * j.open_value
    k.data.qvel[j.dof] = 0.0


def test_in_physics_the_left_burner_on_heats_the_apple_on_it(stove):
    from uamcts.sim.predicates import object_location

    assert object_location(stove, "apple") == "burner_left"
    assert stove.states.hot["apple"] is False
    _knob(stove, "burner_right", 1.0)  # the other burner
    stove.step(20)
    assert stove.states.appliance_on(stove, "burner_right")
    assert stove.states.hot["apple"] is False
    _knob(stove, "burner_right", 0.0)
    _knob(stove, "burner_left", 1.0)
    stove.step(20)
    assert stove.states.hot["apple"] is True and stove.states.hot["mug"] is False
    assert stove.model.geom_rgba[stove.km.indicators["burner_left"], 3] == pytest.approx(0.9)


def test_in_physics_a_knob_turned_under_half_way_heats_nothing(stove):
    _knob(stove, "burner_left", 0.4)
    stove.step(40)
    assert stove.states.hot["apple"] is False
    assert stove.model.geom_rgba[stove.km.indicators["burner_left"], 3] == 0.0
