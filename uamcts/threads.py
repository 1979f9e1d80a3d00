"""How many threads the numerical libraries use: one per process unless the user says otherwise.

Why: the planner's matrix products are small (a 5-member ensemble over about 50 actions), and
OpenBLAS starts as many threads as the machine has cores, whose workers spin while they wait.
On a busy 2-core machine (a second process, or the two workers of ``uamcts eval --workers 2``)
the spinning threads fight for the cores: measured on the CI machine, ``uamcts plan --task T1
--method wm --world symbolic`` spent 122 s planning with two OpenBLAS threads against 3.1 s with
one, while one other process ran; on an idle machine the two took 2.3 and 2.5 s. Parallelism
comes from worker processes instead.

The environment variables are read once, when a library is loaded, so
:func:`limit_for_this_process` sets them (for libraries loaded later and for spawned children)
and also limits the pools of the libraries already loaded (threadpoolctl). Explicit settings
win: a variable the user has set is left alone, and torch's own thread count is set where
training asks for it (``TrainConfig.threads``).
"""

from __future__ import annotations

import os
from contextlib import contextmanager

#: the variables OpenBLAS, MKL and OpenMP read when they are loaded
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


#: numpy's BLAS only: what training commands limit, leaving torch's OpenMP and MKL threads alone
NUMPY_BLAS_VARIABLES = ("OPENBLAS_NUM_THREADS",)


def default_to_one_thread(variables=THREAD_VARIABLES, environ=os.environ) -> dict[str, str]:
    """Set each of ``variables`` the user has not set to ``"1"``; returns those it set.

    Call it before numpy is imported (the CLI does, first thing) so OpenBLAS starts with one
    thread; the variables are inherited by spawned worker processes.
    """
    chosen = {}
    for var in variables:
        if var not in environ:
            environ[var] = chosen[var] = "1"
    return chosen


def limit_for_this_process(threads: int = 1) -> None:
    """Limit this process to ``threads`` BLAS/OpenMP threads, whatever is already loaded.

    For worker processes: a spawned worker imports its task's module, and numpy with it, before
    its initializer runs, so the environment variables alone come too late there.
    """
    for var in THREAD_VARIABLES:
        os.environ[var] = str(threads)
    import torch
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=threads)
    torch.set_num_threads(threads)


@contextmanager
def one_thread():
    """Run a block with one BLAS/OpenMP/torch thread, restoring the counts afterwards.

    The sweep's serial path runs in it: OpenBLAS's products split their sums differently with
    another thread count, and the last bits of a product decide a tie in the tree now and then,
    so a serial episode must run with the workers' one thread to give their results exactly.
    """
    import torch
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads()
    with threadpool_limits(limits=1):
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(before)


def blas_threads() -> int:
    """The largest thread count among the loaded BLAS/OpenMP pools (1 when none is loaded)."""
    from threadpoolctl import threadpool_info

    return max([int(i.get("num_threads", 1)) for i in threadpool_info()] or [1])
