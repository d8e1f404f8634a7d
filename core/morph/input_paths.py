"""What is wrong with a path given as input: missing, or a file where a folder is expected (and the reverse).

"does not exist" is only true when nothing is there; a folder given for a file (or a file for a
folder) is said as such, so the user fixes the argument rather than looking for a lost file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["path_problem"]


def path_problem(path: str | Path, want: str = "file") -> str | None:
    """``None`` when ``path`` is a ``want`` (``"file"`` or ``"folder"``), else what it is instead.

    The answer completes a sentence that starts with the path: ``does not exist``, ``is a
    folder, not a file``, ``is a file, not a folder``, ``is not a regular file`` (a FIFO, a device).
    """
    path = Path(path)
    if want == "folder":
        if path.is_dir():
            return None
        return "is a file, not a folder" if path.exists() else "does not exist"
    if path.is_file():
        return None
    if path.is_dir():
        return "is a folder, not a file"
    return "is not a regular file" if path.exists() else "does not exist"
