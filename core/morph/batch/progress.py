"""The batch's progress display (rich, on stderr): one bar over rows, one line per finished row.

The bar counts rows that reached a final state (complete, skipped, failed for good); its text
shows the counts and which rows are in flight. Each finished attempt prints a line above the
bar (``✓ 0003-a-knight  12.4 s``, ``✗ 0004-a-horse  attempt 1: ValueError: …``; ``↻`` when it will be retried) so the history
stays on screen after the bar is gone. Runs launched by a batch show no bar of their own.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

__all__ = ["batch_progress", "BatchProgress"]

_MARKS = {"complete": "[green]✓[/]", "skipped": "[dim]=[/]", "failed": "[red]✗[/]",
          "invalid": "[red]✗[/]", "retry": "[yellow]↻[/]"}


class BatchProgress:
    """Counts and in-flight rows; ``progress`` is None when the display is off."""

    def __init__(self, progress=None, task=None) -> None:
        self._progress, self._task = progress, task
        self.counts = {"complete": 0, "skipped": 0, "failed": 0}
        self.running: list[str] = []

    def started(self, name: str) -> None:
        self.running.append(name)
        self._refresh()

    def finished(self, name: str, status: str, note: str = "", final: bool = True) -> None:
        """One attempt ended; ``final`` when the row will not be tried again in this batch.

        ``note``: the time, or the error (its first line is shown; the index keeps all of it).
        """
        from rich.markup import escape

        if name in self.running:
            self.running.remove(name)
        mark = _MARKS.get(status if final else "retry", "")
        if self._progress is not None:
            first_line = note.strip().splitlines()[0] if note.strip() else ""
            self._progress.console.print(f"{mark} {name}  {escape(first_line)}".rstrip(), highlight=False)
        if final:
            self.counts["failed" if status == "invalid" else status] += 1
            if self._progress is not None:
                self._progress.advance(self._task)
        self._refresh()

    def _refresh(self) -> None:
        if self._progress is None:
            return
        running = ", ".join(self.running[:3]) + (f" +{len(self.running) - 3}" if len(self.running) > 3 else "")
        self._progress.update(self._task, counts=(f"{self.counts['complete']} done, {self.counts['skipped']} "
                                                  f"skipped, {self.counts['failed']} failed"),
                              running=f"running {running}" if running else "")


@contextlib.contextmanager
def batch_progress(total: int, description: str = "batch", enabled: bool = True) -> Iterator[BatchProgress]:
    if not enabled:
        yield BatchProgress()
        return
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    columns = (TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[counts]}"), TimeElapsedColumn(), TextColumn("ETA"),
               TimeRemainingColumn(), TextColumn("{task.fields[running]}"))
    with Progress(*columns, console=Console(stderr=True), transient=False) as progress:
        task = progress.add_task(description, total=total, counts="", running="")
        bar = BatchProgress(progress, task)
        bar._refresh()
        yield bar
