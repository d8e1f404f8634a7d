"""Decide, before anything runs, what each row of a batch needs.

For every row of the prompts file, in order:

* its folder ``OUT_DIR/<row name>`` is complete → **skip** (the folder, not the index, is the
  truth: a driver killed after a worker finished but before it appended loses nothing) — unless
  scores are asked for and its last index record has none: then it is sent to a worker, which
  only scores it;
* its configuration does not resolve (unknown key, wrong type, unknown plugin) → **invalid**,
  recorded once and not retried, since no attempt could change it;
* otherwise → a :class:`~morph.batch.worker.RowTask` for the executor.

A row's configuration is the batch-wide layering (``resolve``: core defaults < plugins <
``--config`` < batch ``KEY=VALUE`` and options), with the row's overrides and ``run.prompt`` /
``run.output`` on top (:func:`row_layers`: the row's text cells as dotlist, the rest typed).
Resolving in the driver makes every config error appear at once, before a single GPU is asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig

from ..errors import MorphError
from .prompts import BatchRow
from .runfolder import is_complete
from .worker import RowTask

__all__ = ["Resolve", "RowPlan", "plan_rows", "row_layers"]

#: the batch-wide config layering: ``resolve(dotlist, values)`` -> resolved config, where ``dotlist``
#: (KEY=VALUE text) and ``values`` (config key -> typed value) are the row's own, applied above the
#: batch-wide settings (a batch-wide option such as ``--seed`` yields to a row's own key)
Resolve = Callable[[list[str], dict[str, Any]], DictConfig]


@dataclass
class RowPlan:
    """What to do with one row: ``action`` is "skip", "invalid" or "run"."""

    row: BatchRow
    folder: Path
    action: str
    task: RowTask | None = None
    error: str = ""


def row_layers(row: BatchRow, folder: Path) -> tuple[list[str], dict[str, Any]]:
    """The row's ``resolve`` arguments: its text cells as dotlist items; its typed values, prompt and
    folder (batch owns those two keys) as values."""
    dotlist = [f"{key}={value}" for key, value in row.overrides.items()]
    return dotlist, {**row.values, "run.prompt": row.prompt, "run.output": str(folder)}


def plan_rows(rows: list[BatchRow], out_dir: Path, resolve: Resolve, score: bool = False,
              history: dict[int, dict] | None = None, command: str = "morph batch") -> list[RowPlan]:
    """``history``: the index's last record per row (:meth:`BatchIndex.latest`); ``command``: the
    command that runs the batch (named in a Ctrl-C's advice)."""
    plans = []
    for row in rows:
        folder = out_dir / row.name
        if is_complete(folder):
            last = (history or {}).get(row.index) or {}
            if not score or (last.get("score") and last.get("name") == row.name):
                plans.append(RowPlan(row, folder, "skip"))
                continue
        try:
            config = resolve(*row_layers(row, folder))
        except MorphError as exc:
            where = f"{row.source}: " if row.source else ""
            plans.append(RowPlan(row, folder, "invalid", error=f"{where}{type(exc).__name__}: {exc}"))
            continue
        plans.append(RowPlan(row, folder, "run", task=RowTask(row, config, attempt=1, score=score, command=command)))
    return plans
