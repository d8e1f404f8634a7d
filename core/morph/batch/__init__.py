"""``morph batch``: many prompts, one run folder each, in-process or on a Ray cluster.

    from morph.batch import run_batch, RayExecutor

    summary = run_batch("prompts.csv", "out/", retries=1)                      # in this process
    summary = run_batch("prompts.csv", "out/", executor=RayExecutor("auto"))  # one GPU per worker

Layout of ``OUT_DIR``: one run folder per row (``<index>-<prompt slug>/``, complete when its
``run.json`` exists), ``index.jsonl`` (one record per attempt; a row's state is its last record),
``contact_sheet.png`` (one turntable per row) and, while a driver runs, ``.morph-lock`` (one driver at a time).
See ``README.md`` in this folder for running on a real cluster.

Ray is imported only by :class:`RayExecutor` (``pip install morph[batch]``).
"""

from __future__ import annotations

from ..lazy import attach

_EXPORTS = {
    "run_batch": "morph.batch.driver",
    "BatchSummary": "morph.batch.driver",
    "RowOutcome": "morph.batch.driver",
    "BatchRow": "morph.batch.prompts",
    "read_prompts": "morph.batch.prompts",
    "BatchIndex": "morph.batch.index",
    "IndexRecord": "morph.batch.index",
    "BatchWorker": "morph.batch.worker",
    "RowTask": "morph.batch.worker",
    "RowResult": "morph.batch.worker",
    "PluginCache": "morph.batch.plugin_cache",
    "LocalExecutor": "morph.batch.local",
    "RayExecutor": "morph.batch.ray_executor",
    "write_contact_sheet": "morph.batch.contact_sheet",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
