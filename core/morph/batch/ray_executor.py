"""Run a batch on a Ray cluster: one :class:`~morph.batch.worker.BatchWorker` actor per slot.

Each actor asks Ray for ``num_gpus`` GPUs, ``num_cpus`` CPUs and any custom ``resources`` (a
row is one call on an actor, so a row gets exactly what its actor holds). ``num_gpus=None`` asks
for one GPU where the cluster has GPUs and the rows' ``run.device`` can use one (auto, cuda),
else none, so a CPU-only cluster (``--ray local`` on a laptop) works without options. An actor's
CPU threads follow its CPUs: ``OMP_NUM_THREADS`` = ``num_cpus`` (at least 1) and idle OpenMP
threads sleep (:data:`morph.threads.QUIET_OPENMP_ENV`), set in its ``runtime_env`` so that they
hold before torch loads; the user's own ``env_vars`` win. Actors are long-lived:
the plugins an actor builds for its first row serve all its later rows, so weights are loaded
once per worker, not once per row. Actors are created as rows need them, up to ``workers``
(default: as many as the cluster's current resources fit).

A worker process that dies (killed, out of memory, node lost) fails only the row it was
running: the driver gets :class:`ray.exceptions.RayActorError`, records the attempt as failed,
and the next row on that slot starts on a fresh actor. Actors are owned by the driver's job, so
killing the driver stops them too; a re-run finds their rows' folders incomplete and resumes them.

Ray is imported only here, when ``--ray`` is given (``pip install morph[batch]``).
"""

from __future__ import annotations

import math
import os
import sys
import time

from ..errors import ConfigError, MissingDependencyError, MorphError, ServiceError
from ..threads import QUIET_OPENMP_ENV
from .worker import BatchWorker, RowResult, RowTask

__all__ = ["RayExecutor", "split_resources"]


def split_resources(resources: dict | None) -> tuple[float | None, float | None, dict]:
    """``{"CPU": 2, "GPU": 1, "accel": 1}`` -> (num_cpus, num_gpus, custom); Ray takes them apart."""
    custom = dict(resources or {})
    cpus, gpus = custom.pop("CPU", None), custom.pop("GPU", None)
    for name, amount in custom.items():
        if not isinstance(amount, (int, float)) or amount < 0:
            raise ConfigError(f"resource {name!r} asks for {amount!r}; amounts are numbers, 0 or more "
                              f"(e.g. --resources '{{\"CPU\": 4}}')")
    return cpus, gpus, custom


class RayExecutor:
    """Rows as calls on ``BatchWorker`` actors.

    ``address``: ``"auto"`` (a cluster started with ``ray start`` on this machine's network),
    ``"ray://host:10001"`` (Ray Client) or ``"local"``/None (a fresh single-machine instance). If
    this process is already connected to Ray, that connection is used and left open.
    ``runtime_env``: Ray runtime environment of the actors (e.g. ``{"env_vars": {...}}``).
    """

    def __init__(self, address: str | None = "auto", num_gpus: float | None = None, num_cpus: float = 1.0,
                 resources: dict | None = None, workers: int | None = None,
                 runtime_env: dict | None = None, device: str = "auto") -> None:
        cpus, gpus, custom = split_resources(resources)
        self.address = address
        self.device = device
        self.num_cpus = float(cpus if cpus is not None else num_cpus)
        gpus = gpus if gpus is not None else num_gpus
        self.num_gpus = None if gpus is None else float(gpus)  # None: decided from the cluster
        if self.num_cpus < 0 or (self.num_gpus or 0) < 0:
            raise ConfigError(f"a worker cannot ask for {self.num_cpus:g} CPUs and {self.num_gpus or 0:g} GPUs; "
                              f"amounts are 0 or more (e.g. --num-gpus-per-task 1)")
        if workers is not None and workers < 1:
            raise ConfigError(f"--workers {workers}: a batch needs at least one worker")
        self.resources = custom
        self.workers = workers
        self.runtime_env = runtime_env
        self.description = "ray"
        self._owns_connection = False
        self._actor_class = None
        self._idle: list = []
        self._in_flight: dict = {}  # object ref -> (actor, task, submitted at)

    def __enter__(self) -> "RayExecutor":
        ray = _import_ray()
        if not sys.stderr.isatty():
            # Ray colours the "(BatchWorker pid=…)" prefix of every forwarded worker line, terminal or
            # not; a log file gets plain text (the driver reads this at each line it prints)
            os.environ.setdefault("RAY_COLOR_PREFIX", "0")
        if not ray.is_initialized():
            local = self.address in (None, "", "local")
            try:
                if local:
                    ray.init(include_dashboard=False, logging_level="WARNING")
                else:
                    ray.init(address=self.address, logging_level="WARNING")
            except ConnectionError as exc:
                raise ServiceError(f"cannot connect to a Ray cluster at {self.address!r} ({exc}); start one "
                                 f"with `ray start --head` or pass --ray ray://HOST:10001") from exc
            self._owns_connection = True
        if self.num_gpus is None or self.workers is None:
            cluster = ray.cluster_resources()
            self.num_gpus = self.default_gpus(cluster) if self.num_gpus is None else self.num_gpus
            try:
                self.workers = self._fitting_workers(cluster) if self.workers is None else self.workers
            except MorphError:
                self.__exit__(None, None, None)
                raise
        options = {"num_cpus": self.num_cpus, "num_gpus": self.num_gpus, "max_restarts": 0,
                   "max_task_retries": 0, "runtime_env": self.worker_runtime_env()}
        if self.resources:
            options["resources"] = self.resources
        self._actor_class = ray.remote(BatchWorker).options(**options)
        self.description = f"ray ({self.workers} workers × {self.num_gpus:g} GPU)"
        return self

    def __exit__(self, *exc_info) -> None:
        ray = _import_ray()
        for actor in self._idle + [actor for actor, _, _ in self._in_flight.values()]:
            ray.kill(actor)
        self._idle.clear()
        self._in_flight.clear()
        if self._owns_connection:
            ray.shutdown()

    def default_gpus(self, cluster: dict) -> float:
        """GPUs per worker when not given: 1 if the cluster has any and ``device`` may use CUDA, else 0."""
        device = str(self.device or "auto")
        if device.startswith("cuda"):
            return 1.0  # asked for explicitly: a cluster without GPUs is refused by _fitting_workers
        return 1.0 if device == "auto" and cluster.get("GPU", 0.0) > 0 else 0.0

    def worker_runtime_env(self) -> dict:
        """The user's ``runtime_env`` plus thread settings sized by ``num_cpus`` (the user's env_vars win)."""
        runtime_env = dict(self.runtime_env or {})
        threads = {"OMP_NUM_THREADS": str(max(1, math.floor(self.num_cpus))), **QUIET_OPENMP_ENV}
        runtime_env["env_vars"] = {**threads, **dict(runtime_env.get("env_vars") or {})}
        return runtime_env

    def _fitting_workers(self, total: dict) -> int:
        """How many actors of this shape the cluster's current resources hold (at least one must)."""
        gpus = self.default_gpus(total) if self.num_gpus is None else self.num_gpus
        needs = {"CPU": self.num_cpus, "GPU": gpus, **self.resources}
        fits = [math.floor(total.get(name, 0.0) / amount + 1e-9) for name, amount in needs.items() if amount > 0]
        count = min(fits) if fits else 1
        if count < 1:
            have = {name: total.get(name, 0.0) for name in needs}
            raise ServiceError(f"the Ray cluster has {have}, too little for one worker asking for {needs}; "
                             f"lower --num-gpus-per-task/--resources, add nodes, or pass --workers N to wait "
                             f"for an autoscaler to add them")
        return count

    def capacity(self) -> int:
        return self.workers - len(self._in_flight)

    def in_flight(self) -> int:
        return len(self._in_flight)

    def submit(self, task: RowTask) -> None:
        actor = self._idle.pop() if self._idle else self._actor_class.remote()
        ref = actor.run_row.remote(task)
        self._in_flight[ref] = (actor, task, time.perf_counter())

    def next_result(self) -> tuple[RowTask, RowResult]:
        ray = _import_ray()
        from ray.exceptions import RayActorError, RayError

        ready, _ = ray.wait(list(self._in_flight), num_returns=1)
        actor, task, submitted = self._in_flight.pop(ready[0])
        try:
            result = ray.get(ready[0])
        except RayActorError as exc:
            ray.kill(actor)  # its slot gets a fresh actor on the next submit
            return task, RowResult(status="failed", time_s=time.perf_counter() - submitted,
                                   error=f"worker died while running the row: {_first_line(exc)}")
        except RayError as exc:
            self._idle.append(actor)
            return task, RowResult(status="failed", time_s=time.perf_counter() - submitted,
                                   error=f"{type(exc).__name__}: {_first_line(exc)}")
        self._idle.append(actor)
        return task, result


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise MissingDependencyError("--ray needs the `ray` package: pip install 'morph[batch]' (or pip install ray)") from exc
    return ray
