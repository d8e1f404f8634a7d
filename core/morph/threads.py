"""CPU threads: how many, and how they wait. One place for torch's and numba's thread pools.

Why: torch (its bundled libgomp) and numba (its ``omp`` threading layer, on the system libgomp)
each keep an OpenMP pool of one thread per CPU. By default a libgomp thread that finishes its
share of a parallel region *spins* for a while instead of sleeping, so the two pools burn each
other's cores, and a neighbouring busy process makes every barrier wait for a descheduled
thread that its siblings are busy spinning against: a tiny run measured 1.8× (and up to 50×)
slower beside one busy single-threaded process. ``OMP_WAIT_POLICY=PASSIVE`` makes idle threads
sleep; it is read once, when the OpenMP runtime loads, so :func:`prepare_environment` must run
before torch or numba is imported (the CLI's entry point and Ray workers' ``runtime_env`` do).

Thread count: ``run.threads`` (``morph run --threads N``) when > 0, else ``OMP_NUM_THREADS``
when the user (or Ray, from a worker's ``num_cpus``) set it, else the CPUs this process may run
on (``os.sched_getaffinity``: a container's or ``taskset``'s limit, not the host's core count).
"""

from __future__ import annotations

import os
import sys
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
    """Size torch's intra-op pool and numba's pool to ``requested`` (0: :func:`default_threads`).

    Returns the count used. numba's pool cannot grow past its size at import
    (``NUMBA_NUM_THREADS``), so its count is capped there.
    """
    from .errors import ConfigError

    if requested < 0:
        raise ConfigError(f"run.threads={requested}: pass 0 (auto: the CPUs available) or a positive count")
    threads = requested or default_threads()
    import torch

    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    if "numba" in sys.modules or _numba_importable():
        _configure_numba(threads)
    return threads


def _numba_importable() -> bool:
    from importlib.util import find_spec

    return find_spec("numba") is not None


def _configure_numba(threads: int) -> None:
    import numba

    numba.set_num_threads(max(1, min(threads, int(numba.config.NUMBA_NUM_THREADS))))
