"""``OUT_DIR/index.jsonl``: the append-only history of a batch, one record per attempt.

Each line is one JSON object (see :data:`FIELDS`); the current state of a row is its last
record. Only the driver appends (workers return their results to it), so a cluster with many
nodes never has two writers on a shared filesystem. A line is written with one ``write`` call,
flushed and fsynced; a line cut short by a killed driver is skipped when read, and the next
append starts on a fresh line so it never glues onto the fragment.

The index is the history, not the source of truth: a row is done when its run folder is
complete (see :mod:`morph.batch.plan`), so a driver killed between a worker finishing and the
append loses nothing — the re-run finds the folder complete and records it.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

__all__ = ["INDEX_NAME", "FIELDS", "STATUSES", "IndexRecord", "BatchIndex", "now_iso", "invocation_id"]

INDEX_NAME = "index.jsonl"

#: status values: "complete" (the run folder is complete), "failed" (this attempt raised or its
#: worker died; ``error`` says why), "invalid" (the row's configuration does not resolve; not
#: retried, since no attempt can change it)
STATUSES = ("complete", "failed", "invalid")


@dataclass
class IndexRecord:
    """One attempt at one row.

    ``time_s``: wall time of the attempt in the worker (seconds; 0 for a row found complete on
    disk). ``attempt``: 1-based, counted within one ``morph batch`` invocation (``batch`` names
    it). ``error``: one line; ``traceback``: the worker's traceback of a failed attempt (the
    worker may run on another machine, whose stderr nobody reads). ``plugins_built``: plugin
    instances the worker had to construct for this row (0 when it reused those it built for an
    earlier row). ``resumed``: the attempt continued a
    checkpoint left by an earlier one. ``score``: MV-CLIP ``{"color", "shape"}`` with ``--score``.
    """

    row: int
    name: str
    prompt: str
    status: str
    output: str
    attempt: int = 1
    time_s: float = 0.0
    error: str = ""
    traceback: str = ""
    score: dict | None = None
    worker: str = ""
    plugins_built: int | None = 0
    resumed: bool = False
    finished: str = field(default_factory=lambda: now_iso())
    batch: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


FIELDS = tuple(IndexRecord.__dataclass_fields__)


def now_iso() -> str:
    """UTC time, ISO 8601 with seconds (``2026-01-31T12:00:00Z``)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def invocation_id() -> str:
    """Names one ``morph batch`` invocation in its records: UTC time, host and pid."""
    return f"{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}-{socket.gethostname()}-{os.getpid()}"


class BatchIndex:
    """Reader and appender of one ``index.jsonl``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def append(self, record: IndexRecord | dict) -> None:
        data = record.as_dict() if isinstance(record, IndexRecord) else dict(record)
        line = json.dumps(data, sort_keys=False, ensure_ascii=False) + "\n"
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.path, "a+b") as handle:
            if handle.tell() > 0:
                handle.seek(-1, os.SEEK_END)
                if handle.read(1) != b"\n":
                    line = "\n" + line  # the previous writer died mid-line
            handle.write(line.encode("utf-8"))
            handle.flush()
            os.fsync(handle.fileno())

    def records(self) -> list[dict]:
        """Every readable record, in file order (a torn line is skipped)."""
        if not self.path.is_file():
            return []
        records = []
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                obj = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(obj, dict) and "row" in obj:
                records.append(obj)
        return records

    def latest(self) -> dict[int, dict]:
        """row index -> its last record."""
        return {record["row"]: record for record in self.records()}
