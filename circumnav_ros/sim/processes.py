"""Independent simulations in parallel: spawned worker processes, interruptible."""
from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from typing import Any, Callable, Sequence


def map_processes(fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]],
                  workers: int = 1) -> list[Any]:
    """
    Return ``[fn(*job) for job in jobs]``, in that order, over ``workers`` processes.

    Processes are spawned (safe beside DDS threads); ``workers`` <= 1, or a single job, runs
    in this process. Interrupted (SIGINT, SIGTERM) or failed, it does not wait for the
    running jobs: it terminates the workers and re-raises.
    """
    if workers <= 1 or len(jobs) <= 1:
        return [fn(*job) for job in jobs]
    ctx = multiprocessing.get_context('spawn')
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    try:
        out = list(pool.map(fn, *zip(*jobs)))
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        for child in multiprocessing.active_children():
            child.terminate()
        raise
    pool.shutdown()
    return out
