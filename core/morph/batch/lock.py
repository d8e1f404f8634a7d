"""One driver per OUT_DIR: the claim every owned folder has (``morph.owned_folder.claim_folder``).

Two drivers on the same folder would run rows twice and interleave the index. The claim is an
exclusive ``flock`` on ``OUT_DIR/.morph-lock``; the operating system releases it when the
holding process dies, however it dies, so a killed driver never blocks a re-run (its lock file
is taken over with a notice). Each row's run folder is claimed in turn by the run that writes it.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Iterator

from ..owned_folder import LOCK_NAME, claim_folder

__all__ = ["LOCK_NAME", "batch_lock"]


@contextlib.contextmanager
def batch_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold the claim of ``out_dir`` (created if needed) for the duration of the block."""
    with claim_folder(out_dir, "morph batch"):
        yield Path(out_dir) / LOCK_NAME
