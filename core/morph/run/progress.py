"""The run's progress bar (rich, on stderr): step, loss, skipped steps, elapsed time and ETA."""

from __future__ import annotations

import contextlib
from typing import Iterator

__all__ = ["run_progress"]


class _Bar:
    def __init__(self, progress, task) -> None:
        self._progress, self._task = progress, task

    def update(self, step: int, loss: float | None, skipped: int, note: str = "") -> None:
        text = "–" if loss is None else f"{loss:.4g}"
        self._progress.update(self._task, completed=step, loss=text, skipped=skipped, note=note)


class _NoBar:
    def update(self, step: int, loss: float | None, skipped: int, note: str = "") -> None:
        pass


@contextlib.contextmanager
def run_progress(total: int, start: int, description: str, enabled: bool = True) -> Iterator[_Bar | _NoBar]:
    """Yield an object with ``update(step, loss, skipped, note)``; a no-op when not ``enabled``."""
    if not enabled:
        yield _NoBar()
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                               TimeRemainingColumn)

    console = Console(stderr=True)
    # below 120 columns the prompt and the bar give way, so that the numbers are never cut with "…"
    narrow = console.width < 120
    columns = (TextColumn("[bold]{task.description}"), BarColumn(bar_width=10 if narrow else 40),
               MofNCompleteColumn(), TextColumn("loss {task.fields[loss]}"),
               TextColumn("skipped {task.fields[skipped]}"), TimeElapsedColumn(), TextColumn("ETA"),
               TimeRemainingColumn(), TextColumn("{task.fields[note]}"))
    if narrow and len(description) > 16:
        description = description[:15] + "…"
    with Progress(*columns, console=console, transient=False) as progress:
        # the description is the user's prompt: escaped, so "[/]" in it prints literally
        task = progress.add_task(escape(description), total=total, completed=start, loss="–", skipped=0, note="")
        yield _Bar(progress, task)
