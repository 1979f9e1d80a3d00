"""One BLAS thread per process: the CLI's defaults and the worker processes' limit."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys

from uamcts.threads import NUMPY_BLAS_VARIABLES, THREAD_VARIABLES, blas_threads, default_to_one_thread


def test_defaults_fill_only_what_the_user_left_unset():
    env = {"OMP_NUM_THREADS": "4"}
    chosen = default_to_one_thread(environ=env)
    assert env["OMP_NUM_THREADS"] == "4"  # the user's choice stays
    assert env["OPENBLAS_NUM_THREADS"] == "1" and env["MKL_NUM_THREADS"] == "1"
    assert set(chosen) == {"OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"}


def test_training_commands_leave_torch_threads_alone():
    env: dict[str, str] = {}
    default_to_one_thread(NUMPY_BLAS_VARIABLES, environ=env)
    assert env == {"OPENBLAS_NUM_THREADS": "1"}


def _cli_threads(command: str) -> dict:
    """What a `uamcts COMMAND` process runs with: numpy's OpenBLAS threads, torch's threads, and
    the thread variables the CLI set."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    code = (
        "import json, os, uamcts.cli as c\n"
        "c.build_parser = lambda: (_ for _ in ()).throw(SystemExit(0))\n"  # stop after the defaults
        f"try:\n    c.main([{command!r}])\nexcept SystemExit:\n    pass\n"
        "import numpy, torch, threadpoolctl\n"
        "blas = [i['num_threads'] for i in threadpoolctl.threadpool_info() if i['internal_api'] == 'openblas']\n"
        "print(json.dumps({'openblas': blas, 'torch': torch.get_num_threads(),\n"
        "                  'env': {k: os.environ.get(k) for k in c.THREAD_VARIABLES}}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def test_the_cli_starts_numpy_and_torch_with_one_thread():
    got = _cli_threads("plan")
    assert got["openblas"] and set(got["openblas"]) == {1}
    assert got["torch"] == 1


def test_training_commands_limit_numpy_only():
    got = _cli_threads("train-wm")
    assert set(got["openblas"]) == {1}
    # torch's OpenMP and MKL pools keep their defaults: train-wm sets them with --threads
    assert got["env"]["OMP_NUM_THREADS"] is None and got["env"]["MKL_NUM_THREADS"] is None


def _probe(_):
    from uamcts.threads import blas_threads as probe

    return probe()


def test_an_eval_worker_runs_one_blas_thread():
    # the initializer runs after the worker has imported numpy (through this test module's
    # imports of uamcts), which is why it limits the loaded pools and not only the environment
    from uamcts.agent.evaluation import _worker_init

    env_before = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    try:
        for k in THREAD_VARIABLES:  # a parent with no limit: the worker must set its own
            os.environ.pop(k, None)
        ctx = mp.get_context("spawn")
        with ctx.Pool(1, initializer=_worker_init) as pool:
            assert pool.map(_probe, [0]) == [1]
    finally:
        for k, v in env_before.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_blas_threads_reports_a_count():
    assert blas_threads() >= 1
