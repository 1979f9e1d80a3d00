"""Object states that geometry alone does not carry: clean, hot, cold, sliced, microwave on.

They are part of the simulated world (snapshotted with MjData) and change only through physical
conditions, checked by the rules in :meth:`ObjectStates.update` every few physics steps:

* clean: a cleanable object inside the sink basin while the faucet lever is open;
* hot: a heatable object inside the closed microwave while it runs, or on a burner that is on;
* cold: a coolable object inside the fridge while its door is closed;
* microwave on: latched by a press of its button with the door closed; opening the door stops it;
* sliced: set by the Slice primitive once the knife has cut through (see ``Kitchen.slice``).

Each rule's visible consequence is written into the model (the mug's dirt, the water, the burner
glow, the microwave light), so rendered frames show the state a VLM is asked about.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uamcts.sim.geometry import points_in_box
from uamcts.domain.vocabulary import OBJECTS

# Normalised control values above which an appliance control counts as "on".
CONTROL_ON = 0.5
# A button counts as pressed beyond this fraction of its travel.
BUTTON_PRESSED = 0.6


_CHANGEABLE = tuple(o for o in OBJECTS if o.cleanable or o.heatable or o.coolable)
_CHANGEABLE_NAMES = tuple(o.name for o in _CHANGEABLE)


def _members(kitchen, receptacles: list[str]) -> dict[str, str]:
    """Which changeable objects lie inside which of ``receptacles`` (region boxes only: an
    object in the basin or on a burner needs no support check for these rules)."""
    names = _CHANGEABLE_NAMES
    bodies = [kitchen.km.objects[n].body for n in names]
    pos = kitchen.data.xpos[bodies]
    out: dict[str, str] = {}
    for r in receptacles:
        c, R, half = kitchen.region_frame(r)
        for n, inside in zip(names, points_in_box(pos, c, R, half)):
            if inside and n not in out:
                out[n] = r
    return out


@dataclass
class ObjectStates:
    clean: dict[str, bool] = field(default_factory=dict)
    hot: dict[str, bool] = field(default_factory=lambda: {o.name: False for o in OBJECTS if o.heatable})
    cold: dict[str, bool] = field(default_factory=lambda: {o.name: False for o in OBJECTS if o.coolable})
    sliced: dict[str, bool] = field(default_factory=lambda: {o.name: False for o in OBJECTS if o.sliceable})
    microwave_on: bool = False
    _button_was_pressed: bool = False

    def copy(self) -> "ObjectStates":
        return ObjectStates(
            dict(self.clean), dict(self.hot), dict(self.cold), dict(self.sliced),
            self.microwave_on, self._button_was_pressed,
        )

    def appliance_on(self, kitchen, appliance: str) -> bool:
        if appliance == "microwave":
            return self.microwave_on
        return kitchen.joint_normalised(f"{appliance}.control") > CONTROL_ON

    def update(self, kitchen) -> None:
        """Apply the rules once. Vectorised over objects: it runs every 10 physics steps."""
        from uamcts.sim.predicates import OPEN_THRESHOLD

        door_open = kitchen.joint_normalised("microwave.joint") > OPEN_THRESHOLD
        pressed = kitchen.joint_normalised("microwave.control") > BUTTON_PRESSED
        if pressed and not self._button_was_pressed:  # rising edge toggles the latch
            self.microwave_on = (not self.microwave_on) and not door_open
        self._button_was_pressed = pressed
        if door_open:
            self.microwave_on = False
        faucet = self.appliance_on(kitchen, "faucet")
        fridge_closed = kitchen.joint_normalised("fridge.joint") <= OPEN_THRESHOLD
        burners = {b: self.appliance_on(kitchen, b) for b in ("burner_left", "burner_right")}
        active = {
            "sink_basin": faucet,
            "microwave": self.microwave_on,
            "fridge": fridge_closed,
            **burners,
        }
        if any(active.values()):
            inside = _members(kitchen, [r for r, on in active.items() if on])
            held = getattr(kitchen, "grasped", None)
            for o in _CHANGEABLE if inside else ():  # mostly nothing is inside (every 5 steps)
                if o.name == held:
                    continue
                where = inside.get(o.name)
                if where is None:
                    continue
                if o.cleanable and where == "sink_basin":
                    self.clean[o.name] = True
                if o.heatable and where in ("microwave", "burner_left", "burner_right"):
                    self.hot[o.name] = True
                    if o.coolable:
                        self.cold[o.name] = False
                if o.coolable and where == "fridge":
                    self.cold[o.name] = True
                    if o.heatable:
                        self.hot[o.name] = False
        self._show(kitchen, faucet, burners)

    def _show(self, kitchen, faucet: bool, burners: dict[str, bool]) -> None:
        rgba, ind = kitchen.model.geom_rgba, kitchen.km.indicators
        rgba[ind["faucet"], 3] = 0.6 if faucet else 0.0
        rgba[ind["microwave"], 3] = 1.0 if self.microwave_on else 0.0
        for b, on in burners.items():
            rgba[ind[b], 3] = 0.9 if on else 0.0
        rgba[ind["mug_dirt"], 3] = 0.0 if self.clean.get("mug", False) else 1.0
        for o in ("bread", "tomato"):
            rgba[ind[f"{o}_cut"], 3] = 1.0 if self.sliced.get(o, False) else 0.0
