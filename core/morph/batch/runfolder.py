"""What batch needs to know about a run folder: is it complete, can it be resumed.

"Complete" follows the run folder format of :mod:`morph.run.outputs`: ``run.json`` is written
last, says ``status: complete``, and lists every file with its size. A folder left by a killed
worker therefore never looks done, and neither does one whose files were truncated or deleted
afterwards (the sizes no longer match), whatever else it holds. Only sizes are compared, not
hashes: this check runs for every row of every re-run.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["is_complete", "has_checkpoint"]


def is_complete(folder: str | Path) -> bool:
    from ..run.outputs import RUN_FORMAT, RUN_MARKER

    marker = Path(folder) / RUN_MARKER
    try:
        manifest = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(manifest, dict) or manifest.get("format") != RUN_FORMAT or manifest.get("status") != "complete":
        return False
    for name, facts in (manifest.get("files") or {}).items():
        path = Path(folder) / name
        if not path.is_file() or path.stat().st_size != (facts or {}).get("bytes"):
            return False
    return True


def has_checkpoint(folder: str | Path) -> bool:
    from ..run.checkpoint import CHECKPOINT_NAME

    return (Path(folder) / CHECKPOINT_NAME).is_file()
