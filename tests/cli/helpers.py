"""What the fault tests share: run ``morph`` as the console script does, and fingerprint a folder."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import pytest

__all__ = ["morph", "folder_hash", "one_line"]


def morph(monkeypatch, *args) -> int:
    """Run ``morph ARGS`` in this process through ``morph_cli.app.main``; returns the exit code."""
    from morph_cli.app import main

    monkeypatch.setattr(sys, "argv", ["morph", *map(str, args)])
    monkeypatch.setenv("MORPH_DEBUG", "0")  # recorded, so the "1" that `--debug` sets is undone after the test
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code or 0


def folder_hash(folder: Path) -> dict:
    """relative path -> SHA-256 of every file under ``folder``: what a user would compare."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def one_line(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())
