"""Ordinary faults of the machine (disk full, no permission, missing path) as one line with the fix."""

from __future__ import annotations

import errno

__all__ = ["os_error_line"]

_FIXES = {
    errno.ENOSPC: "the disk is full: free some space or write to another disk (-o)",
    errno.EDQUOT: "the disk quota is used up: free some space or write to another disk (-o)",
    errno.EACCES: "check its permissions, or choose a folder you can write to",
    errno.EPERM: "check its permissions, or choose a folder you can write to",
    errno.EROFS: "the file system is read-only: choose another folder",
    errno.ENOENT: "check the path (a folder on the way may be missing)",
    errno.ENOTDIR: "a part of the path is a file, not a folder: check the path",
    errno.EISDIR: "it is a folder: name a file instead",
    errno.EEXIST: "it exists already: choose another name",
    errno.ENAMETOOLONG: "the name is too long: choose a shorter one",
    errno.EMFILE: "too many open files: raise the limit (ulimit -n) or run fewer things at once",
}


def os_error_line(exc: OSError) -> str:
    """``exc`` as one line: what failed, on which path, and what to do (no traceback)."""
    paths = [str(p) for p in (exc.filename, exc.filename2) if p]
    what = exc.strerror or (str(exc).splitlines() or [type(exc).__name__])[0]
    where = f" ({' -> '.join(paths)})" if paths else ""
    fix = _FIXES.get(exc.errno, "check the path and try again; --debug shows where it happened")
    return f"{what}{where}: {fix}"
