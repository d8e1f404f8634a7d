"""A folder's files laid out as ``huggingface_hub`` caches a download, for tests that find weights offline.

``models--ORG--NAME/blobs/SHA256`` holds each file once, ``snapshots/COMMIT/PATH`` links to it and
``refs/main`` names the commit: the layout ``huggingface_hub`` writes (and reads with
``HF_HUB_OFFLINE=1``), written by hand here because the library only fills it by downloading.
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

__all__ = ["put_in_hub_cache"]


def put_in_hub_cache(cache: Path, repo: str, folder: Path, commit: str = "0" * 40) -> Path:
    """Every file of ``folder`` as a cached download of ``repo`` (blobs named by hash, snapshot symlinks);
    returns the snapshot folder."""
    root = Path(cache) / f"models--{repo.replace('/', '--')}"
    snapshot = root / "snapshots" / commit
    (root / "blobs").mkdir(parents=True, exist_ok=True)
    for path in sorted(p for p in Path(folder).rglob("*") if p.is_file()):
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        blob = root / "blobs" / digest
        shutil.copyfile(path, blob)
        link = snapshot / path.relative_to(folder)
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(os.path.relpath(blob, link.parent))
    (root / "refs").mkdir(exist_ok=True)
    (root / "refs" / "main").write_text(commit)
    return snapshot
