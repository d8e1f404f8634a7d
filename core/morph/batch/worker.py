"""The batch worker: runs rows one after another in one process, loading plugins once.

The same class runs in-process (:mod:`morph.batch.local`) and as a Ray actor
(:mod:`morph.batch.ray_executor` wraps it with ``ray.remote``), so both executors share one
implementation of a row. A row is one call of the run engine into the row's folder
(``config.run.output``); the worker decides how to enter that folder:

* complete (its completion marker exists) — nothing to do; reported complete, not re-run, so a
  row is never generated twice even if a driver sends it again;
* partial with a checkpoint (a killed or failed earlier attempt) — resumed from the checkpoint;
* partial without one, or with a checkpoint that cannot be read — restarted (``overwrite``).

Any exception of the run is caught and returned as a failed result, so one bad row never takes
the worker (and the other rows) down; a Ctrl-C (``KeyboardInterrupt``, also one hidden behind an
error of C++ code) is never a row's failure: it stops the batch (``morph.interrupts``). With scoring, a complete row is scored afterwards; a
scoring error leaves the row complete (the asset exists) with the error and no score. Only the
driver writes the index.
"""

from __future__ import annotations

import os
import socket
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig

from ..interrupts import raise_if_interrupt
from .plugin_cache import PluginCache
from .prompts import BatchRow
from .runfolder import is_complete, has_checkpoint

__all__ = ["RowTask", "RowResult", "BatchWorker", "continue_hint"]


@dataclass(frozen=True)
class RowTask:
    """One attempt at one row: the row, its resolved config (``run.output`` = its folder)."""

    row: BatchRow
    config: DictConfig
    attempt: int = 1
    score: bool = False
    command: str = "morph batch"  # the command whose re-run continues an interrupted row (Ctrl-C advice)

    @property
    def folder(self) -> Path:
        from ..run import section_config

        return Path(section_config(self.config, "run").output)


@dataclass
class RowResult:
    """What a worker reports for one attempt (see :class:`morph.batch.index.IndexRecord`)."""

    status: str  # "complete" | "failed"
    time_s: float = 0.0
    error: str = ""
    traceback: str = ""
    score: dict | None = None
    worker: str = ""
    plugins_built: int = 0  # plugin instances this row constructed (0: all reused from earlier rows)
    resumed: bool = False
    already_complete: bool = False


class BatchWorker:
    """Runs :class:`RowTask` s; keeps plugin instances in a :class:`PluginCache` between them."""

    def __init__(self) -> None:
        self.plugins = PluginCache()

    def identity(self) -> str:
        """``host:pid`` of the process running the rows."""
        return f"{socket.gethostname()}:{os.getpid()}"

    def run_row(self, task: RowTask) -> RowResult:
        started = time.perf_counter()
        built_before = self.plugins.built
        result = RowResult(status="failed", worker=self.identity())
        try:
            if is_complete(task.folder):
                result.already_complete = True
            else:
                result.resumed = self._run(task.config, task.folder, task.command)
                if not is_complete(task.folder):
                    from ..errors import RunError

                    raise RunError(f"the run engine returned but {task.folder} is not complete "
                                   f"(no completion marker); this is a bug in the engine")
            result.status = "complete"
        except Exception as exc:  # noqa: BLE001 - a row's failure of any kind is reported, not raised
            raise_if_interrupt(exc)  # a Ctrl-C that C++ code re-raised as its own error is no failure
            result.error = f"{type(exc).__name__}: {exc}"
            result.traceback = traceback.format_exc()
        if result.status == "complete" and task.score:
            try:
                result.score = self._score(task)
            except Exception as exc:  # noqa: BLE001 - the asset is done; a failed score is only reported
                raise_if_interrupt(exc)
                result.error = f"scoring failed: {type(exc).__name__}: {exc}"
                result.traceback = traceback.format_exc()
        result.time_s = time.perf_counter() - started
        result.plugins_built = self.plugins.built - built_before
        return result

    def _score(self, task: RowTask) -> dict:
        """MV-CLIP (color and shape turntables) of the finished row, with the run's own renderer."""
        from ..scoring.score import ScoreTarget, score_targets

        metric = self.plugins(task.config, "metric")
        renderer = self.plugins(task.config, "renderer")
        scores = score_targets([ScoreTarget(task.folder, task.row.prompt)], metric, renderer)[0]
        return {"color": scores["color"], "shape": scores["shape"]}

    def _run(self, config: DictConfig, folder: Path, command: str) -> bool:
        """Run the engine into ``folder``; returns True when it resumed a checkpoint."""
        from ..errors import CheckpointError, ConfigError

        if folder.exists() and has_checkpoint(folder):
            try:
                self._engine(config, command, resume=True, overwrite=False)
                return True
            except (CheckpointError, ConfigError):
                pass  # an unreadable checkpoint, or one of other settings: start the row again
        self._engine(config, command, resume=False, overwrite=folder.exists())
        return False

    def _engine(self, config: DictConfig, command: str, resume: bool, overwrite: bool) -> Path:
        from ..run.engine import run

        return run(config, resume=resume, overwrite=overwrite, progress=False, plugin_factory=self.plugins,
                   resume_hint=continue_hint(command))


def continue_hint(command: str) -> str:
    """How to continue an interrupted batch of ``command`` (``morph batch`` or ``morph eval``)."""
    return f"the same `{command}` command again (finished runs are kept, the interrupted one resumes)"
