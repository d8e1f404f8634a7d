"""Run a batch in this process, one row after another (the default of ``morph batch``).

One :class:`~morph.batch.worker.BatchWorker` serves every row, so plugins (and their weights)
are loaded once for the whole batch, exactly as one Ray actor does for its rows.
"""

from __future__ import annotations

from .worker import BatchWorker, RowResult, RowTask

__all__ = ["LocalExecutor"]


class LocalExecutor:
    """Sequential, in-process; ``next_result`` runs the submitted row."""

    description = "local"

    def __init__(self) -> None:
        self.worker = BatchWorker()
        self._pending: RowTask | None = None

    def __enter__(self) -> "LocalExecutor":
        return self

    def __exit__(self, *exc_info) -> None:
        self.worker.plugins.clear()

    def capacity(self) -> int:
        return 0 if self._pending is not None else 1

    def in_flight(self) -> int:
        return 0 if self._pending is None else 1

    def submit(self, task: RowTask) -> None:
        if self._pending is not None:
            raise RuntimeError("LocalExecutor runs one row at a time; call next_result() first")
        self._pending = task

    def next_result(self) -> tuple[RowTask, RowResult]:
        task, self._pending = self._pending, None
        if task is None:
            raise RuntimeError("next_result() called with nothing submitted")
        return task, self.worker.run_row(task)
