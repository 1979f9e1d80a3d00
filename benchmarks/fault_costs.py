"""What a failing model service costs an episode: `uamcts plan` against a local server that hangs,
cuts its answers short or closes the connection, beside the same episode with no service at all.

    python benchmarks/fault_costs.py [--timeout 5] [--steps 20]

Runs a symbolic T1 episode with the `wm+llm` method: once with the `uniform` prior (no service),
then with the `openai` prior pointed at the fault server of the test suite
(`tests/models/fault_server.py`, on 127.0.0.1) in each mode; prints one JSON line per run: the
wall time, the prior's calls, fallbacks by reason and the seconds its circuit breaker was open.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "models"))


def _plan(extra: list[str], steps: int) -> dict:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "uamcts.cli", "plan", "--task", "T1", "--world",
                        "symbolic", "--seed", "0", "--method", "wm+llm", "--max-steps", str(steps),
                        "--json", *extra], capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    d = json.loads(p.stdout) if p.returncode == 0 else {}
    u = d.get("backend_usage", {}).get("prior", {})
    return {"rc": p.returncode, "wall_s": round(wall, 1), "steps": d.get("steps"),
            "prior_calls": u.get("calls"), "fallbacks": u.get("fallbacks"),
            "reasons": u.get("fallback_reasons"), "breaker_open_s": u.get("breaker_open_s")}


def main() -> int:
    from fault_server import FaultServer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=5.0)
    ap.add_argument("--steps", type=int, default=20)
    args = ap.parse_args()
    print(json.dumps({"mode": "no service (uniform prior)",
                      **_plan(["--prior", "uniform"], args.steps)}), flush=True)
    srv = FaultServer("hang")
    try:
        opts = json.dumps({"base_url": srv.url, "model": "m", "timeout": args.timeout, "retries": 3})
        for mode in ("hang", "cut", "close"):
            srv.mode = mode
            print(json.dumps({"mode": mode, **_plan(["--prior", "openai", "--prior-options", opts],
                                                    args.steps)}), flush=True)
    finally:
        srv.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
