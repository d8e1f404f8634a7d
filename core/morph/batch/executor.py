"""The interface between the batch driver and whatever runs the rows.

The driver keeps the queue, the retries and the index; an executor only runs attempts:

    with executor:
        while work remains:
            while queue and executor.capacity() > 0:
                executor.submit(task)
            task, result = executor.next_result()   # blocks until one attempt ends

:class:`~morph.batch.local.LocalExecutor` runs one row at a time in this process;
:class:`~morph.batch.ray_executor.RayExecutor` runs one row per Ray actor, many at once.
"""

from __future__ import annotations

from typing import Protocol

from .worker import RowResult, RowTask

__all__ = ["Executor"]


class Executor(Protocol):
    #: shown in the progress bar and summary, e.g. "local" or "ray (4 workers)"
    description: str

    def __enter__(self) -> "Executor": ...

    def __exit__(self, *exc_info) -> None: ...

    def capacity(self) -> int:
        """How many more attempts may be submitted now."""

    def in_flight(self) -> int:
        """Attempts submitted whose result has not been returned by ``next_result``."""

    def submit(self, task: RowTask) -> None: ...

    def next_result(self) -> tuple[RowTask, RowResult]:
        """Block until one submitted attempt ends (a dead worker is a failed result)."""
