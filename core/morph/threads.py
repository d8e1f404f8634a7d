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
from typing import MutableMapping

__all__ = ["QUIET_OPENMP_ENV", "prepare_environment", "available_cpus", "default_threads", "configure_threads"]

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

    The hash-grid kernels (:mod:`morph.render.hashgrid_cpu`) follow torch's count. numba's own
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
