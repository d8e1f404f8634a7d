"""``run_batch``: a prompts file -> one run folder per row, ``index.jsonl``, a contact sheet.

The driver holds ``OUT_DIR``'s lock, plans the rows (:mod:`morph.batch.plan`), feeds the
executor, retries failed attempts up to ``retries`` times, appends one index record per attempt
and finally writes the contact sheet. Exactly-once rests on three facts:

1. a row's folder name is fixed by the row (``<index>-<slug>``), so a row has one folder;
2. the engine writes its completion marker last, and a complete folder is never run again — the
   driver skips it and a worker handed it anyway reports it complete without touching it;
3. an incomplete folder (a killed driver or worker) is resumed from its checkpoint, or restarted
   when it has none, on the next attempt.

So killing anything loses at most the rows in flight, and re-running the same command finishes
the rest.
"""

from __future__ import annotations

import dataclasses
import time
from collections import deque
from typing import Callable
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from ..interrupts import Interrupted, stop_point
from .contact_sheet import CONTACT_SHEET_NAME, SheetTile, TURNTABLE_NAME, write_contact_sheet
from .executor import Executor
from .index import INDEX_NAME, BatchIndex, IndexRecord, invocation_id
from .lock import batch_lock
from .plan import Resolve, plan_rows
from .progress import batch_progress
from .prompts import BatchRow, duplicates_warning, read_prompts
from .worker import RowResult, RowTask, continue_hint

__all__ = ["run_batch", "BatchSummary", "RowOutcome", "CONTACT_SHEET_NAME"]


@dataclass
class RowOutcome:
    """A row's state after a batch: ``status`` complete | failed | invalid; ``skipped`` when it was
    complete before this batch started; ``attempts`` made by this batch."""

    row: int
    name: str
    prompt: str
    status: str
    output: str
    skipped: bool = False
    attempts: int = 0
    time_s: float = 0.0
    error: str = ""
    score: dict | None = None

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class BatchSummary:
    out_dir: Path
    rows: list[RowOutcome]
    executor: str
    elapsed_s: float
    contact_sheet: Path | None = None
    index: Path | None = None

    @property
    def failed(self) -> list[RowOutcome]:
        """Rows not complete after this batch (failed or invalid)."""
        return [row for row in self.rows if row.status != "complete"]

    @property
    def counts(self) -> dict:
        """``rows``; ``made`` by this batch; ``skipped`` (complete before it); ``failed``."""
        return {"rows": len(self.rows),
                "made": sum(row.status == "complete" and not row.skipped for row in self.rows),
                "skipped": sum(row.skipped for row in self.rows),
                "failed": len(self.failed)}

    def as_dict(self) -> dict:
        return {"out_dir": str(self.out_dir), "executor": self.executor, "elapsed_s": self.elapsed_s,
                "counts": self.counts, "index": str(self.index) if self.index else None,
                "contact_sheet": str(self.contact_sheet) if self.contact_sheet else None,
                "rows": [row.as_dict() for row in self.rows]}


def _warn(message: str) -> None:
    import warnings

    warnings.warn(message, stacklevel=3)


def _default_resolve(dotlist: list[str], values: dict) -> DictConfig:
    from ..run import resolve_config

    return resolve_config(None, dotlist, values=values)


def run_batch(prompts_file: str | Path, out_dir: str | Path, *, resolve: Resolve | None = None,
              executor: Executor | None = None, retries: int = 1, score: bool = False,
              progress: bool = True, contact_sheet: bool = True,
              warn: Callable[[str], None] | None = None, command: str = "morph batch",
              overwrite: bool = False) -> BatchSummary:
    """Generate every row of ``prompts_file`` into ``out_dir``; see the module docstring.

    ``resolve``: the batch-wide config layering (``resolve(dotlist, values)``, the row's own on top ->
    resolved config: :data:`morph.batch.plan.Resolve`), e.g. built
    from ``--config`` and ``KEY=VALUE``; default: core defaults and plugin defaults only.
    ``executor``: default :class:`~morph.batch.local.LocalExecutor`. ``retries``: extra attempts
    per failed row (0 = try once). ``score``: MV-CLIP of each finished row into the index.
    ``warn``: how a warning about the prompts file (repeated prompts) is shown (default
    ``warnings.warn``). ``command``: the command running the batch, named in the advice a Ctrl-C
    prints (``morph eval`` runs its prompt set through here). ``overwrite``: write into an existing
    folder morph did not make (its ``index.jsonl`` and contact sheet are replaced, its other files
    kept); without it such a folder is refused (:mod:`morph.batch.lock`).

    Ctrl-C (``morph.interrupts``): the first stops after the step in progress of the row in
    progress (its checkpoint written) and raises ``Interrupted``; between rows, before the next
    row. A second stops at once. Rows finished so far are kept; the same command continues.
    """
    if retries < 0:
        from ..errors import ConfigError

        raise ConfigError(f"retries={retries}; pass 0 (try each row once) or more")
    started = time.perf_counter()
    rows = read_prompts(prompts_file)
    repeated = duplicates_warning(prompts_file, rows)
    if repeated:
        (warn or _warn)(repeated)
    out_dir = Path(out_dir).expanduser().resolve()
    if executor is None:
        from .local import LocalExecutor

        executor = LocalExecutor()
    with batch_lock(out_dir, overwrite):
        index = BatchIndex(out_dir / INDEX_NAME)
        batch = invocation_id()
        outcomes = _Outcomes(rows, out_dir, index, batch)
        plans = plan_rows(rows, out_dir, resolve or _default_resolve, score=score, history=outcomes.history,
                          command=command)
        for plan in plans:
            if plan.action == "skip":
                outcomes.skipped(plan.row)
        queue = deque(plan.task for plan in plans if plan.action == "run")
        with batch_progress(len(rows), enabled=progress) as bar:
            for plan in plans:
                if plan.action == "skip":
                    bar.finished(plan.row.name, "skipped", "already complete")
                elif plan.action == "invalid":
                    outcomes.invalid(plan.row, plan.error)
                    bar.finished(plan.row.name, "invalid", plan.error)
            if queue:
                with executor, _rows_stop_point(outcomes, out_dir, command) as stop:
                    _drive(executor, queue, retries, outcomes, bar, stop)
        sheet = None
        if contact_sheet:
            sheet = write_contact_sheet([_tile(outcome) for outcome in outcomes.rows],
                                        out_dir / CONTACT_SHEET_NAME)
    return BatchSummary(out_dir, outcomes.rows, executor.description, time.perf_counter() - started,
                        sheet, index.path)


def _rows_stop_point(outcomes: "_Outcomes", out_dir: Path, command: str):
    """Ctrl-C between rows: what the batch keeps (its finished rows) and how it goes on."""
    def kept() -> str:
        done = sum(outcome.status == "complete" for outcome in outcomes.rows)
        return (f"stopped at once; kept: {done} of {len(outcomes.rows)} rows finished in {out_dir} (the row in "
                f"progress resumes from its last checkpoint). Continue with: {continue_hint(command)}")

    notice = lambda: _stderr("stopping after the step in progress (Ctrl-C again to stop now)…")  # noqa: E731
    return stop_point(notice, kept)


def _stderr(text: str) -> None:
    import sys

    print(text, file=sys.stderr, flush=True)


def _drive(executor: Executor, queue: deque, retries: int, outcomes: "_Outcomes", bar, stop) -> None:
    while queue or executor.in_flight():
        if stop.requested and not executor.in_flight():
            done = sum(outcome.status == "complete" for outcome in outcomes.rows)
            raise Interrupted(f"interrupted between rows; kept: {done} of {len(outcomes.rows)} rows finished in "
                              f"{outcomes.out_dir}. Continue with: {continue_hint(queue[0].command)}")
        while queue and executor.capacity() > 0 and not stop.requested:
            task = queue.popleft()
            executor.submit(task)
            bar.started(task.row.name)
        task, result = executor.next_result()
        outcomes.attempted(task, result)
        retry = result.status != "complete" and task.attempt <= retries
        note = (f"{result.time_s:.1f} s" + (" (resumed)" if result.resumed else "")
                if result.status == "complete" else f"attempt {task.attempt}: {result.error}")
        bar.finished(task.row.name, result.status, note, final=not retry)
        if retry:
            queue.append(dataclasses.replace(task, attempt=task.attempt + 1))


class _Outcomes:
    """Per-row outcomes of this batch, kept in file order, and the index records behind them."""

    def __init__(self, rows: list[BatchRow], out_dir: Path, index: BatchIndex, batch: str) -> None:
        self.index, self.batch, self.out_dir = index, batch, out_dir
        self.history = index.latest()
        self._by_row = {row.index: RowOutcome(row.index, row.name, row.prompt, "failed",
                                              str(out_dir / row.name)) for row in rows}

    @property
    def rows(self) -> list[RowOutcome]:
        return list(self._by_row.values())

    def skipped(self, row: BatchRow) -> None:
        outcome = self._by_row[row.index]
        outcome.status, outcome.skipped = "complete", True
        last = self.history.get(row.index)
        if last is not None and last.get("status") == "complete" and last.get("name") == row.name:
            outcome.time_s, outcome.score = last.get("time_s", 0.0), last.get("score")
            return
        # complete on disk but not in the index: the driver died after the worker finished
        self._append(row, "complete", attempt=0, error="", result=RowResult("complete"))

    def invalid(self, row: BatchRow, error: str) -> None:
        outcome = self._by_row[row.index]
        outcome.status, outcome.error, outcome.attempts = "invalid", error, 1
        self._append(row, "invalid", attempt=1, error=error, result=RowResult("failed"))

    def attempted(self, task: RowTask, result: RowResult) -> None:
        outcome = self._by_row[task.row.index]
        outcome.status, outcome.attempts, outcome.time_s = result.status, task.attempt, result.time_s
        outcome.error, outcome.score, outcome.skipped = result.error, result.score, result.already_complete
        self._append(task.row, result.status, task.attempt, result.error, result)

    def _append(self, row: BatchRow, status: str, attempt: int, error: str, result: RowResult) -> None:
        self.index.append(IndexRecord(
            row=row.index, name=row.name, prompt=row.prompt, status=status, output=str(self.out_dir / row.name),
            attempt=attempt, time_s=round(result.time_s, 3), error=error, traceback=result.traceback,
            score=result.score,
            worker=result.worker, plugins_built=result.plugins_built, resumed=result.resumed, batch=self.batch))


def _tile(outcome: RowOutcome) -> SheetTile:
    caption = f"{outcome.row} {outcome.prompt}"
    if outcome.status != "complete":
        return SheetTile(caption, None, outcome.status)
    return SheetTile(caption, Path(outcome.output) / TURNTABLE_NAME)
