"""Pictures of imagined States: a State written into a scratch copy of the kitchen and rendered.

Scorers that read pixels (a VLM) must score states the world model only imagined. The
:class:`ImaginedRenderer` keeps its own :class:`~uamcts.sim.kitchen.Kitchen` (its own model
copy: writing into it never touches the live kitchen) and, for each State, writes what the State
carries: every object's pose, the normalised door / drawer joints and appliance controls, the base
pose, and the facts' object states with their visible consequences (the mug's dirt, the running
water, the burner glow, the microwave light, a cut loaf). No physics is stepped: the picture shows
exactly the imagined State, interpenetrations and all. The robot's arm stays in its home posture.

    renderer = ImaginedRenderer(layout="galley", like=live_kitchen)   # copy the episode's jitter
    rgb = renderer.render(imagined_state, camera="overview")
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from uamcts.domain.state import FEATURE_INDEX, State
from uamcts.domain.vocabulary import APPLIANCES, FACT_INDEX, OBJECTS, OPENABLES


class ImaginedRenderer:
    def __init__(self, layout: str = "galley", robot: str = "Panda", width: int = 128,
                 height: int | None = None, like=None):
        from uamcts.sim.kitchen import Kitchen, KitchenConfig
        from uamcts.sim.render import KitchenRenderer

        if like is not None:
            layout, robot = like.config.layout, like.config.robot
        self.kitchen = Kitchen(KitchenConfig(layout=layout, robot=robot))
        if like is not None:
            self.copy_episode(like)
        mujoco.mj_forward(self.kitchen.model, self.kitchen.data)
        self._renderer = KitchenRenderer(self.kitchen, width, height)

    def copy_episode(self, kitchen) -> None:
        """Take the live kitchen's episode variation (module jitter, colours) and robot posture."""
        m, src = self.kitchen.model, kitchen.model
        m.body_pos[:] = src.body_pos
        m.body_quat[:] = src.body_quat
        m.geom_rgba[:] = src.geom_rgba
        self.kitchen.data.qpos[:] = kitchen.data.qpos

    def write(self, state: State) -> None:
        """Write ``state`` into the scratch kitchen (poses, joints, controls, base, object states)."""
        from uamcts.sim.geometry import Pose2D

        k, f = self.kitchen, np.asarray(state.features, dtype=np.float64)
        facts = np.asarray(state.facts, dtype=bool)
        q = k.data.qpos
        for o in OBJECTS:
            oi = k.km.objects[o.name]
            i = FEATURE_INDEX[f"{o.name}.x"]
            quat = f[i + 3: i + 7]
            n = float(np.linalg.norm(quat))
            q[oi.qpos: oi.qpos + 3] = f[i: i + 3]
            q[oi.qpos + 3: oi.qpos + 7] = quat / n if n > 1e-9 else (1.0, 0.0, 0.0, 0.0)
        joints = [f"{r.name}.joint" for r in OPENABLES] + [
            f"{a.name}.control" for a in APPLIANCES if a.name != "microwave"]
        for name in joints:
            j = k.km.joints[name]
            q[j.qpos] = float(np.clip(f[FEATURE_INDEX[name]], 0.0, 1.0)) * j.open_value
        i = FEATURE_INDEX["base.x"]
        k.set_base_pose(Pose2D(float(f[i]), float(f[i + 1]), math.atan2(f[i + 2], f[i + 3])))
        states = k.states

        def holds(key: str) -> bool:
            idx = FACT_INDEX.get(key)
            return bool(facts[idx]) if idx is not None else False

        for o in OBJECTS:
            if o.cleanable:
                states.clean[o.name] = holds(f"clean({o.name})")
            if o.sliceable:
                states.sliced[o.name] = holds(f"sliced({o.name})")
        states.microwave_on = holds("is_on(microwave)")
        states._show(k, holds("is_on(faucet)"),
                     {b: holds(f"is_on({b})") for b in ("burner_left", "burner_right")})
        mujoco.mj_forward(k.model, k.data)

    def render(self, state: State, camera: str = "overview") -> np.ndarray:
        self.write(state)
        return self._renderer.render(camera)

    def close(self) -> None:
        self._renderer.close()


__all__ = ["ImaginedRenderer"]
