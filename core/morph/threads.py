"""CPU threads: how many, and how they wait; one place that sizes torch's pool (the field kernels follow it).

Why: torch's OpenMP threads (libgomp) that finish their share of a parallel region *spin* for a
while instead of sleeping. Beside a busy process, every barrier then waits for a descheduled
thread while its siblings burn the remaining core spinning, and any other pool in the process
(numba's OpenMP layer, the field kernels' threads) is starved the same way: a step of a tiny run
took 27× longer beside one busy single-threaded process (``morph bench contention``).
``OMP_WAIT_POLICY=PASSIVE`` makes idle threads sleep (no measurable slowdown beside that process
then); it is read once, when the OpenMP runtime loads, so :func:`prepare_environment` must run
before torch or numba is imported (the CLI's entry point and Ray workers' ``runtime_env`` do).

Thread count: ``run.threads`` (``morph run --threads N``) when > 0, else ``OMP_NUM_THREADS``
when the user (or Ray, from a worker's ``num_cpus``) set it, else the CPUs this process may run
on (``os.sched_getaffinity``: a container's or ``taskset``'s limit, not the host's core count).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, MutableMapping, Sequence, TypeVar

__all__ = ["QUIET_OPENMP_ENV", "prepare_environment", "available_cpus", "default_threads", "configure_threads",
           "run_parallel"]

Item = TypeVar("Item")

#: set (unless the user set them) before an OpenMP runtime loads: idle threads sleep, not spin
QUIET_OPENMP_ENV = {"OMP_WAIT_POLICY": "PASSIVE", "KMP_BLOCKTIME": "0"}


def prepare_environment(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Put :data:`QUIET_OPENMP_ENV` into ``environ`` (default ``os.environ``) where unset; returns what it set.

    Only effective before torch/numba are imported (OpenMP reads it once at load).
    """
    environ = os.environ if environ is None else environ
    added = {key: value for key, value in QUIET_OPENMP_ENV.items() if key not in environ}
    environ.update(added)
    return added


def available_cpus() -> int:
    """CPUs this process may run on (affinity mask), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _env_threads() -> int | None:
    try:
        value = int(os.environ.get("OMP_NUM_THREADS", "").split(",")[0])
    except ValueError:
        return None
    return value if value > 0 else None


def default_threads() -> int:
    """``OMP_NUM_THREADS`` when set to a positive number, else :func:`available_cpus`."""
    return _env_threads() or available_cpus()


def configure_threads(requested: int = 0) -> int:
    """Size torch's intra-op pool to ``requested`` (0: :func:`default_threads`); returns the count used.

    The hash-grid kernels (:mod:`morph.kernels.hashgrid_encode`) follow torch's count. numba's own
    pool is left alone on purpose: launching it (``numba.set_num_threads`` does) makes its OpenMP
    layer call ``omp_set_num_threads`` on the libgomp it shares with torch, changing torch's count
    behind this function's back.
    """
    from .errors import ConfigError

    if requested < 0:
        raise ConfigError(f"run.threads={requested}: pass 0 (auto: the CPUs available) or a positive count")
    threads = requested or default_threads()
    import torch

    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    return threads


# The pool of run_parallel: Python threads for numba's ``nogil`` kernels (the hash grid, the CPU
# rasterizer). Not numba's own ``parallel=True`` pool: see configure_threads.
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_lock = threading.Lock()
_DONE = object()


def _forget_pool() -> None:
    global _pool, _pool_size
    _pool, _pool_size = None, 0  # a forked child has none of the parent's threads: start a new pool when needed


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def run_parallel(task: Callable[[Item], object], items: Sequence[Item], threads: int) -> None:
    """``task(item)`` for every item on up to ``threads`` threads, this one included.

    Dynamic: each thread takes the next item when it is free, so which thread runs an item
    varies; results do not when every item writes only its own outputs (the callers' contract).
    A task's exception is re-raised here once all threads have stopped.
    """
    global _pool, _pool_size
    threads = min(threads, len(items))
    if threads <= 1:
        for item in items:
            task(item)
        return
    with _pool_lock:
        if _pool is None or _pool_size < threads - 1:
            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool, _pool_size = ThreadPoolExecutor(max_workers=threads - 1,
                                                   thread_name_prefix="morph-kernels"), threads - 1
        pool = _pool
    pending, lock = iter(items), threading.Lock()

    def drain() -> None:
        while True:
            with lock:
                item = next(pending, _DONE)
            if item is _DONE:
                return
            task(item)

    helpers = [pool.submit(drain) for _ in range(threads - 1)]
    try:
        drain()  # the calling thread works too rather than waiting
    finally:
        for helper in helpers:
            helper.result()  # re-raises a helper's exception here
