"""What batch needs to know about a run folder: is it complete, can it be resumed.

"Complete" is :func:`morph.run.folder.is_complete` (``run.json`` written last, listing every
file with its size), re-exported here so batch code has one place to ask.
"""

from __future__ import annotations

from pathlib import Path

from ..run.folder import is_complete

__all__ = ["is_complete", "has_checkpoint"]


def has_checkpoint(folder: str | Path) -> bool:
    from ..run.checkpoint import CHECKPOINT_NAME

    return (Path(folder) / CHECKPOINT_NAME).is_file()
