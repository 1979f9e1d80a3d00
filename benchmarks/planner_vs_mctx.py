"""Planner throughput against a plain-Python node-based PUCT and, if JAX and mctx are
installed, DeepMind's mctx (muzero_policy and gumbel_muzero_policy) at batch 1.

Outside the test suite. Run:  python benchmarks/planner_vs_mctx.py [--sims 20000] [--cpu-time]

All three search the same trivial problem: 16 actions, depth up to 20, no rollout (mctx's
recurrent_fn returns fixed small rewards and a zero value; its compile time is reported apart).
"""

from __future__ import annotations

import argparse
import json
import time

from uamcts.planner import Planner, preset
from uamcts.planner.benchmark import reference_puct
from uamcts.planner.toy import TrivialModel


def _timer(cpu: bool):
    return time.process_time if cpu else time.perf_counter


def bench_uamcts(sims: int, clock) -> dict:
    m = TrivialModel(num_actions=16, max_depth=20)
    out = {}
    for name, kw in (("full", {}), ("wm", {})):
        best = 0.0
        for _ in range(3):
            p = Planner(preset(name, num_simulations=sims, horizon=0, **kw))
            t0 = clock()
            p.search(0, m, rng=0)
            best = max(best, sims / (clock() - t0))
        out[f"uamcts_{name}_sims_per_s"] = best
    return out


def bench_reference(sims: int, clock) -> dict:
    m = TrivialModel(num_actions=16, max_depth=20)
    best = 0.0
    for _ in range(3):
        t0 = clock()
        reference_puct(m, 0, sims)
        best = max(best, sims / (clock() - t0))
    return {"reference_puct_sims_per_s": best}


def bench_mctx(sims: int) -> dict:
    try:
        import jax
        import jax.numpy as jnp
        import mctx
    except ImportError:
        return {"mctx": "not installed (pip install jax mctx)"}
    A = 16

    def recurrent_fn(params, rng_key, action, embedding):
        d = embedding + 1
        out = mctx.RecurrentFnOutput(reward=jnp.full(action.shape, 0.005),
                                     discount=jnp.where(d >= 20, 0.0, 0.95),
                                     prior_logits=jnp.zeros(action.shape + (A,)),
                                     value=jnp.zeros(action.shape))
        return out, d

    root = mctx.RootFnOutput(prior_logits=jnp.zeros((1, A)), value=jnp.zeros(1),
                             embedding=jnp.zeros(1, dtype=jnp.int32))
    res = {}
    for name, policy in (("muzero", mctx.muzero_policy), ("gumbel", mctx.gumbel_muzero_policy)):
        fn = jax.jit(lambda key, p=policy: p(params=(), rng_key=key, root=root,
                                             recurrent_fn=recurrent_fn, num_simulations=sims))
        key = jax.random.PRNGKey(0)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(key))
        res[f"mctx_{name}_compile_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        jax.block_until_ready(fn(key))
        res[f"mctx_{name}_sims_per_s"] = sims / (time.perf_counter() - t0)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sims", type=int, default=20000)
    ap.add_argument("--cpu-time", action="store_true",
                    help="divide by process CPU time (steadier on a shared machine)")
    a = ap.parse_args()
    clock = _timer(a.cpu_time)
    out = {"sims": a.sims, "clock": "process_time" if a.cpu_time else "perf_counter"}
    out.update(bench_uamcts(a.sims, clock))
    out.update(bench_reference(a.sims, clock))
    out.update(bench_mctx(min(a.sims, 4096)))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
