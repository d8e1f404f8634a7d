"""Atomic file and folder writes: write to a temporary sibling, then ``os.replace``.

A reader never sees a half-written file; an interrupted write leaves only a ``.tmp-*`` sibling
that the next write replaces.

A full disk is recognised here, once, for every output morph writes: a write that fails with
``ENOSPC``/``EDQUOT`` anywhere in its exception chain, or fails (with any error) while less than
:data:`FULL_MARGIN` — or less than the write still needed (``expected_bytes``) — is free on that
disk, becomes a ``DiskFullError`` that says how much the write needs and how much is free. The
free-space test is needed because writers implemented outside Python (torch's zip writer given a
path, safetensors, USD) report a full disk with their own exception types and texts, which differ
between file systems, and some remove their partial file first; messages are never matched.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable, Iterator

from .errors import DiskFullError, MorphError
from .interrupts import undo_on_stop

__all__ = ["atomic_path", "write_bytes", "write_text", "write_json", "write_torch", "atomic_directory",
           "disk_is_full", "free_bytes", "FULL_MARGIN"]

#: a failed write with less than this free on its disk counts as a full disk (whatever the error)
FULL_MARGIN = 1 << 20
_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def free_bytes(path: str | os.PathLike) -> int:
    """Bytes free to this user on the disk holding ``path`` (its nearest existing folder)."""
    folder = Path(path)
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return shutil.disk_usage(folder).free


def disk_is_full(exc: BaseException, path: str | os.PathLike, still_needed: int = 0) -> bool:
    """Whether ``exc``, raised while writing ``path``, means the disk (or quota) is full.

    True for an ``OSError`` with errno ``ENOSPC``/``EDQUOT`` anywhere in the exception chain, and
    for any exception while less than :data:`FULL_MARGIN` — or less than ``still_needed``, the
    bytes the write had yet to write — is free there (see the module docstring; some writers
    remove their partial file before they raise, so the disk no longer looks full).
    """
    seen, current = set(), exc
    while current is not None and id(current) not in seen:
        if isinstance(current, OSError) and current.errno in _FULL_ERRNOS:
            return True
        seen.add(id(current))
        current = current.__cause__ or current.__context__
    try:
        return free_bytes(path) < max(FULL_MARGIN, still_needed)
    except OSError:
        return False


def _size(path: Path) -> int:
    """Bytes of a file, or of every file under a folder (0 when gone)."""
    try:
        if path.is_file():
            return path.stat().st_size
        return sum(os.path.getsize(os.path.join(root, name)) for root, _, files in os.walk(path) for name in files)
    except OSError:
        return 0


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists():
        path.unlink()


@contextlib.contextmanager
def _full_disk_guard(target: Path, tmp_holder: list, expected_bytes: int | None) -> Iterator[None]:
    """Remove the temporary file or folder of a failed write into ``target``; a full disk becomes ``DiskFullError``.

    ``tmp_holder``: [temporary path] once it exists. The free space is judged before the
    temporary is removed (a full disk has room again afterwards), reported after. A
    ``DiskFullError`` from a write inside (one file of a folder being built) is restated for
    ``target``, the path the user named.
    """
    try:
        yield
    except BaseException as exc:
        tmp = tmp_holder[0] if tmp_holder else None
        written = _size(tmp) if tmp is not None and isinstance(exc, Exception) else 0
        full = isinstance(exc, DiskFullError) or (
            isinstance(exc, Exception) and not isinstance(exc, MorphError)
            and disk_is_full(exc, target.parent, (expected_bytes or 0) - written))
        if tmp is not None:
            _remove(tmp)
        if not full:
            raise
        needed = max(expected_bytes or 0, written, getattr(exc, "needed", 0))
        raise DiskFullError(target, needed, free_bytes(target.parent), estimated=bool(expected_bytes)) from exc


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None,
                expected_bytes: int | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it is renamed onto ``path``.

    ``expected_bytes``: about how large the file will be, for the message of a full disk.
    """
    path = Path(path)
    holder: list[Path] = []
    with _full_disk_guard(path, holder, expected_bytes):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".tmp-{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
        os.close(fd)
        holder.append(Path(tmp))
        with undo_on_stop(lambda: _remove(Path(tmp))):  # a second Ctrl-C leaves the old file, whole
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
            yield Path(tmp)
            os.replace(tmp, path)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    with atomic_path(path, expected_bytes=len(data)) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj, indent: int = 2) -> Path:
    return write_text(path, json.dumps(obj, indent=indent, sort_keys=False) + "\n")


def write_torch(path: str | os.PathLike, obj, expected_bytes: int | None = None) -> Path:
    """``torch.save(obj)`` to ``path`` atomically.

    Written through a Python file object, not a path: torch's zip writer then writes with
    Python's ``write``, so a full disk arrives as ``OSError(ENOSPC)`` in the exception chain
    (given a path, it writes in C++ and reports only its own ``RuntimeError``).
    """
    import torch

    with atomic_path(path, expected_bytes=expected_bytes) as tmp:
        with open(tmp, "wb") as handle:
            torch.save(obj, handle)
    return Path(path)


def _undo_swap(path: Path, tmp: Path, old: Path) -> None:
    """Put the old folder back if the swap stopped between its two renames; drop the new one unless it is in place."""
    if old.exists() and not path.exists():
        os.replace(old, path)
    elif old.exists():
        shutil.rmtree(old, ignore_errors=True)  # the new folder is in place, whole
    _remove(tmp)


@contextlib.contextmanager
def atomic_directory(path: str | os.PathLike, overwrite: bool = False,
                     before_swap: Callable[[Path], None] | None = None,
                     expected_bytes: int | None = None) -> Iterator[Path]:
    """Build a whole folder under a temporary name, then move it into place.

    ``overwrite``: replace an existing folder (the old one is removed only after the new one is
    complete). Without it an existing folder is an ``OutputExistsError``. ``before_swap(tmp)``
    runs once the body is done, just before the move (a last check may still refuse). This replaces whatever
    is there: commands that replace a user-named folder use ``morph.owned_folder.replace_folder``,
    which replaces only a folder morph wrote. ``expected_bytes``: about how large the folder will
    be, for the message of a full disk.
    """
    from .errors import OutputExistsError

    path = Path(path)
    if path.exists() and not overwrite:
        raise OutputExistsError(f"output folder {path} exists; pass --overwrite or choose another -o")
    holder: list[Path] = []
    with _full_disk_guard(path, holder, expected_bytes):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{path.name}.", dir=path.parent))
        holder.append(tmp)
        old = path.with_name(f".old-{path.name}.{os.getpid()}")
        with undo_on_stop(lambda: _undo_swap(path, tmp, old)):  # a second Ctrl-C leaves the old folder, whole
            yield tmp
            if before_swap is not None:
                before_swap(tmp)
            if path.exists():
                os.replace(path, old)
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, path)
