"""``log.jsonl``: one JSON object per optimisation step, appended and flushed as the run goes.

Record keys: ``step``, ``loss``, ``t`` (the diffusion timestep: an int when the batch shares one,
as by default, a list of per-object timesteps otherwise, ``[]`` without diffusion), ``grad_norm_uncond``
and ``grad_norm_cond`` (norms of the two parts of the SDS gradient, thesis Eq. 4.13; null for
the reconstruction objective), ``resolution`` (render side in pixels), ``skipped`` (the gradient
was non-finite and was not applied), ``skipped_total``, ``seconds`` (wall time of the step) and
``sigma_z`` (σ(z) of the first 5 components after the step: their place in the box, 0 = lower
edge, 1 = upper edge; a coefficient that walks to 0 or 1 is drifting).

The log streams rather than being rewritten atomically: a crash can cut its last line, and on
resume every record at or after the checkpoint's step (the steps that will be run again) is
dropped, so the resumed log reads as if the run had never stopped.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

__all__ = ["LOG_NAME", "StepLog", "read_log"]

LOG_NAME = "log.jsonl"


def _clean(value):
    """JSON has no NaN/inf: write them as null so every line stays parseable by any reader."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


class StepLog:
    """Appends step records to ``<folder>/log.jsonl``; ``keep_before`` trims records of redone steps."""

    def __init__(self, folder: str | Path, keep_before: int = 0) -> None:
        self.path = Path(folder) / LOG_NAME
        kept = [r for r in read_log(self.path) if r.get("step", -1) < keep_before] if keep_before else []
        with open(self.path, "w", encoding="utf-8") as handle:
            handle.writelines(json.dumps(r) + "\n" for r in kept)
        self._handle = open(self.path, "a", encoding="utf-8")

    def write(self, record: dict) -> None:
        self._handle.write(json.dumps({k: _clean(v) for k, v in record.items()}) + "\n")
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()

    def __enter__(self) -> "StepLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_log(path: str | Path) -> list[dict]:
    """Records of a log file; a cut last line (crash while writing) is ignored."""
    path = Path(path)
    if not path.is_file():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return records
