"""One driver per OUT_DIR, and only in a folder morph made as a batch (``morph.owned_folder``).

Two drivers on the same folder would run rows twice and interleave the index. The claim is an
exclusive ``flock`` on ``OUT_DIR/.morph-lock``; the operating system releases it when the
holding process dies, however it dies, so a killed driver never blocks a re-run (its lock file
is taken over with a notice). Each row's run folder is claimed in turn by the run that writes it.

``OUT_DIR`` is marked as a ``batch`` folder: re-running the same command re-enters it (that is how
a batch resumes), while a folder morph did not make (a user's ``index.jsonl`` and
``contact_sheet.png``) is refused without ``--overwrite``
(:func:`morph.owned_folder.claim_output_folder`).
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Iterator

from ..atomic import write_text
from ..owned_folder import LOCK_NAME, FolderKind, check_output_folder, claim_output_folder
from .contact_sheet import CONTACT_SHEET_NAME
from .index import INDEX_NAME

__all__ = ["LOCK_NAME", "BATCH_FOLDER", "batch_lock", "check_batch_folder"]


def _is_batch_index(path: Path) -> bool:
    """Whether ``path`` reads as a batch index an earlier morph wrote (its first line a morph record)."""
    with open(path, encoding="utf-8") as handle:
        first = handle.readline()
    record = json.loads(first) if first.strip() else None
    return isinstance(record, dict) and {"row", "name", "status", "output"} <= set(record)


#: what a batch folder holds; folders from before markers count when their index reads as morph's
BATCH_FOLDER = FolderKind("batch", ("**",), legacy_proof=INDEX_NAME, what="batch folder",
                          legacy_test=_is_batch_index)


_OUTPUTS = f"{INDEX_NAME}, {CONTACT_SHEET_NAME} and one run folder per row"


def check_batch_folder(out_dir: str | Path, overwrite: bool = False) -> None:
    """Refuse at once an ``out_dir`` morph did not make (without ``overwrite``), before anything loads."""
    check_output_folder(out_dir, BATCH_FOLDER, overwrite, _OUTPUTS)


@contextlib.contextmanager
def batch_lock(out_dir: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """Hold the claim of ``out_dir`` (created if needed) for the duration of the block.

    With ``overwrite``, a folder morph did not make is taken over: its ``index.jsonl`` is
    replaced by an empty one (a batch appends to its own history, never to a user's file).
    """
    with claim_output_folder(out_dir, BATCH_FOLDER, overwrite, "morph batch", _OUTPUTS) as fresh:
        index = Path(out_dir) / INDEX_NAME
        if fresh and index.exists():
            write_text(index, "")
        yield Path(out_dir) / LOCK_NAME
