"""Progress reporting for long prior builds: a plain callback, and a rich progress bar for it.

Builders take ``progress(stage, done, total)``; ``total`` 0 means "size unknown" (a spinner).
Each new ``stage`` string starts a new bar. The bar goes to stderr so ``--json`` output on
stdout stays clean.
"""

from __future__ import annotations

import contextlib
from typing import Callable, Iterator

__all__ = ["ProgressCallback", "rich_progress", "no_progress"]

ProgressCallback = Callable[[str, int, int], None]


def no_progress(stage: str, done: int, total: int) -> None:
    """A progress callback that reports nothing."""


@contextlib.contextmanager
def rich_progress(transient: bool = False) -> Iterator[ProgressCallback]:
    """Yield a callback that drives a rich progress bar (with ETA) on stderr."""
    from rich.console import Console
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn,
                               TimeElapsedColumn, TimeRemainingColumn)

    columns = (SpinnerColumn(), TextColumn("{task.description}"), BarColumn(bar_width=24), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn())
    tasks: dict[str, int] = {}
    with Progress(*columns, console=Console(stderr=True), transient=transient) as bar:
        def report(stage: str, done: int, total: int) -> None:
            if stage not in tasks:
                tasks[stage] = bar.add_task(stage, total=total or None)
            bar.update(tasks[stage], completed=done, total=total or None)
            if total and done >= total:
                bar.update(tasks[stage], completed=total)

        yield report
