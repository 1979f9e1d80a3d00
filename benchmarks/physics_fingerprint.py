"""Fingerprint the physics of fixed expert episodes, to check that a change leaves it unchanged.

For each case (task, layout, robot, seed) the expert's optimal plan runs in physics, followed by
a few navigations drawn from the seed; after every primitive the fingerprint records the
primitive, its success and physics steps, a hash of the simulation (qpos, qvel, ctrl) and a hash
of the State read from it (facts and features). A change meant to keep the physics (a faster
loop, a refactor) must give the same fingerprint to the bit; one that moves the robot
differently must bump ``skills.motion.MOTION_REVISION`` instead (docs/skills.md).

    python benchmarks/physics_fingerprint.py --out /tmp/before.json        # on the old code
    python benchmarks/physics_fingerprint.py --compare /tmp/before.json    # on the new code

``--compare`` exits 1 at the first difference and names the case and the primitive. Hashes are
of floating-point state: compare on the same machine and the same MuJoCo build.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time

DEFAULT_CASES = (
    "T1/galley/Panda/0", "T2/galley/Panda/1", "T3/l_shape/UR5e/0",
    "T4/island/Sawyer/0", "T5/island/Sawyer/2", "T5/galley/Panda/3",
)
NAVIGATIONS_AFTER = 4  # random navigations after the plan: the base's drive, with the arm tucked


def parse_case(text: str) -> tuple[str, str, str, int]:
    """``"T1/galley/Panda/0"`` -> its parts, the names checked (a ValueError names what is valid)."""
    from uamcts.sim.layouts import resolve_layout
    from uamcts.sim.robots import robot_spec
    from uamcts.domain.tasks import get_task

    parts = text.split("/")
    if len(parts) != 4 or not parts[3].isdigit():
        raise ValueError(f"case {text!r}: expected TASK/LAYOUT/ROBOT/SEED, e.g. T1/galley/Panda/0")
    get_task(parts[0])
    resolve_layout(parts[1])
    robot_spec(parts[2])
    return parts[0], parts[1], parts[2], int(parts[3])


def fingerprint_case(task: str, layout: str, robot: str, seed: int) -> list[str]:
    """One line per primitive: ``action:success:physics_steps:sim_hash-state_hash``."""
    import numpy as np

    from uamcts.skills.env import KitchenEnv
    from uamcts.domain.astar import search
    from uamcts.domain.vocabulary import ACTIONS

    env = KitchenEnv(task, layout=layout, robot=robot)
    _, info = env.reset(seed=seed)
    plan = list(search(info["initial"].facts(), env.task.goal).plan)
    navigations = [a for a in ACTIONS if a.name.startswith("navigate")]
    rng = np.random.default_rng(seed)
    plan += [navigations[i] for i in rng.integers(0, len(navigations), NAVIGATIONS_AFTER)]
    lines = []
    for action in plan:
        _, _, _, _, step = env.step(action.index)
        d, state, outcome = env.kitchen.data, step["state"], step["outcome"]
        sim = hashlib.sha1(d.qpos.tobytes() + d.qvel.tobytes() + d.ctrl.tobytes()).hexdigest()[:12]
        read = hashlib.sha1(state.facts.tobytes() + state.features.tobytes()).hexdigest()[:8]
        lines.append(f"{action.name}:{outcome.success}:{outcome.physics_steps}:{sim}-{read}")
    env.close()
    return lines


def first_difference(old: dict, new: dict) -> str | None:
    for case in old:
        if case not in new:
            return f"{case}: missing"
        for i, (a, b) in enumerate(zip(old[case], new[case])):
            if a != b:
                return f"{case}: primitive {i + 1}: {a} -> {b}"
        if len(old[case]) != len(new[case]):
            return f"{case}: {len(old[case])} primitives -> {len(new[case])}"
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=",".join(DEFAULT_CASES),
                   help="comma-separated TASK/LAYOUT/ROBOT/SEED (default: six cases over T1-T5, three arms)")
    p.add_argument("--out", default=None, help="write the fingerprint here (JSON)")
    p.add_argument("--compare", default=None, help="a fingerprint written before: exit 1 if this one differs")
    args = p.parse_args(argv)
    try:
        cases = [parse_case(c) for c in args.cases.split(",") if c]
        reference = None
        if args.compare:
            with open(args.compare) as f:
                reference = json.load(f)
    except (ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    result: dict[str, list[str]] = {}
    for task, layout, robot, seed in cases:
        key = f"{task}/{layout}/{robot}/{seed}"
        result[key] = fingerprint_case(task, layout, robot, seed)
        print(f"{key}: {len(result[key])} primitives, last {result[key][-1]} "
              f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    if reference is not None:
        diff = first_difference({k: v for k, v in reference.items() if k in result}, result)
        if diff:
            print(f"DIFFERENT: {diff}")
            return 1
        print(f"identical: {len(result)} cases, {sum(map(len, result.values()))} primitives")
    return 0


if __name__ == "__main__":
    sys.exit(main())
