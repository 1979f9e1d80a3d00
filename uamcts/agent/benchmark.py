"""``uamcts bench --only agent``: what one decision of the agent costs with its real models."""

from __future__ import annotations

import time



def measure(quick: bool = False) -> dict:
    from uamcts.agent import Agent, AgentConfig
    from uamcts.agent.bindings import BoundPrior, BoundScorer, KitchenTaskModel, task_view
    from uamcts.planner import Planner
    from uamcts.domain.tasks import get_task
    from uamcts.agent.worlds import SymbolicWorld

    out: dict = {}
    task = get_task("T1")
    world = SymbolicWorld()
    root = world.reset(task, 0)
    repeats = 3 if quick else 10
    for method in ("wm", "full"):
        agent = Agent(AgentConfig(method=method, world="symbolic"))
        # the agent's own settings, a full budget (no early stop) and a fresh planner per call
        cfg = agent.config.planner_config().replace(adaptive_stop=False)
        view = task_view(task)
        scorer = BoundScorer(agent.scorer, view) if agent.scorer is not None else None
        prior = BoundPrior(agent.prior, view) if agent.prior is not None else None
        tm = KitchenTaskModel(task)
        Planner(cfg).search(root, agent.world_model, scorer, prior, task=tm, rng=0)  # warm up
        t0 = time.perf_counter()
        for i in range(repeats):
            Planner(cfg).search(root, agent.world_model, scorer, prior, task=tm, rng=i)
        dt = (time.perf_counter() - t0) / repeats
        key = method.replace("+", "_")
        out[f"agent_decision_ms_{key}"] = 1000.0 * dt
        out[f"agent_simulations_per_s_{key}"] = cfg.num_simulations / dt
        agent.close()
    agent = Agent(AgentConfig(method="full", world="symbolic", max_steps=10 if quick else 25))
    t0 = time.perf_counter()
    r = agent.run_episode("T1", 0)
    out["agent_symbolic_episode_wall_s"] = time.perf_counter() - t0
    out["agent_symbolic_episode_steps"] = r.steps
    agent.close()
    out["config"] = {"task": "T1", "seed": 0, "world": "symbolic",
                     "simulations": int(AgentConfig().num_simulations)}
    return out


__all__ = ["measure"]
