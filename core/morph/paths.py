"""Where morph keeps caches: ``$MORPH_CACHE_DIR`` or the platform user cache (``~/.cache/morph``)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["cache_dir"]


def cache_dir(*parts: str, create: bool = True) -> Path:
    """The morph user cache (created on demand unless ``create=False``), optionally a subfolder of it."""
    root = os.environ.get("MORPH_CACHE_DIR")
    if root:
        base = Path(root)
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "morph"
    path = base.joinpath(*parts)
    if create:
        path.mkdir(parents=True, exist_ok=True)
    return path
