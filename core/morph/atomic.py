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
from .interrupts import stop_point, undo_on_stop

__all__ = ["atomic_path", "write_bytes", "write_text", "write_json", "write_torch", "atomic_directory",
           "replace_together", "finish_interrupted_swaps", "output_mode", "never_replace", "disk_is_full",
           "free_bytes", "FULL_MARGIN"]

#: a failed write with less than this free on its disk counts as a full disk (whatever the error)
FULL_MARGIN = 1 << 20
_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def output_mode(path: str | os.PathLike) -> None:
    """Give ``path`` and, for a folder, everything under it the mode the umask gives a new file or folder.

    ``mkstemp``/``mkdtemp`` make 0600/0700, and some writers (safetensors) recreate their file as
    0600: every output ends as a run folder's files do (0644/0755 under the usual umask 022).
    """
    path = Path(path)
    mask = _umask()
    file_mode, folder_mode = 0o666 & ~mask, 0o777 & ~mask
    if path.is_symlink():
        return
    if not path.is_dir():
        os.chmod(path, file_mode)
        return
    os.chmod(path, folder_mode)
    for root, dirs, files in os.walk(path):
        for name in dirs:
            if not os.path.islink(os.path.join(root, name)):
                os.chmod(os.path.join(root, name), folder_mode)
        for name in files:
            if not os.path.islink(os.path.join(root, name)):
                os.chmod(os.path.join(root, name), file_mode)


#: files that :func:`atomic_path` must create, never replace (:func:`never_replace`)
_CREATE_ONLY: set[str] = set()


@contextlib.contextmanager
def never_replace(path: str | os.PathLike) -> Iterator[None]:
    """Within the block, an atomic write of ``path`` creates it and refuses to replace a file there.

    ``morph.owned_folder.claim_file`` holds this for an output claimed without ``--overwrite``:
    the check before the work cannot see a file that appears during it, the final ``os.link``
    (fails if the name exists) can.
    """
    key = os.path.abspath(path)
    _CREATE_ONLY.add(key)
    try:
        yield
    finally:
        _CREATE_ONLY.discard(key)


def _publish(tmp: Path, path: Path) -> None:
    """Move the finished ``tmp`` onto ``path``: a rename, or for a :func:`never_replace` path a
    hard link that fails on an existing name (so no file there, however new, is lost)."""
    if os.path.abspath(path) not in _CREATE_ONLY:
        os.replace(tmp, path)
        return
    from .errors import OutputExistsError

    refusal = OutputExistsError(f"{path} appeared while morph was writing it and was kept; pass --overwrite to "
                                f"replace it, or choose another output path")
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise refusal from None
    except OSError:  # a file system without hard links: the last check and the rename are not one step
        if path.exists() or path.is_symlink():
            raise refusal from None
        os.replace(tmp, path)
        return
    os.unlink(tmp)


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
            yield Path(tmp)
            output_mode(tmp)  # after the writer: mkstemp makes 0600, and safetensors recreates the file as 0600
            _publish(Path(tmp), path)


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
            output_mode(tmp)  # mkdtemp makes 0700
            if path.exists():
                os.replace(path, old)
                os.replace(tmp, path)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, path)


# --- several entries of one folder replaced as one change -------------------------------------

_TOGETHER = ".tmp-together."
#: written last into a built-aside folder: its presence means the build is complete and its
#: entries are (being) moved into place; it lists them
_JOURNAL = ".morph-swap.json"


def _swap_in(folder: Path, aside: Path) -> None:
    """Move every entry its journal lists from ``aside`` into ``folder``, then remove ``aside``.

    Idempotent: an entry already moved is skipped, so a swap cut short (a killed process) is
    finished by calling this again. A folder entry is first moved into ``aside`` (``.old-NAME``),
    since ``os.replace`` cannot replace a folder that holds files.
    """
    names = json.loads((aside / _JOURNAL).read_text(encoding="utf-8"))["entries"]
    for name in names:
        new, target, old = aside / name, folder / name, aside / f".old-{name}"
        if not new.exists() and not new.is_symlink():
            continue  # moved already
        if target.is_dir() and not target.is_symlink():
            os.replace(target, old)
        os.replace(new, target)
    shutil.rmtree(aside, ignore_errors=True)


def finish_interrupted_swaps(folder: str | os.PathLike) -> None:
    """Complete the swaps of :func:`replace_together` in ``folder`` that a killed process left
    half done (their journal was written), and remove the builds it left unfinished (no journal)."""
    folder = Path(folder)
    if not folder.is_dir():
        return
    for aside in sorted(folder.glob(f"{_TOGETHER}*")):
        if (aside / _JOURNAL).is_file():
            _swap_in(folder, aside)
        elif aside.is_dir():
            shutil.rmtree(aside, ignore_errors=True)


@contextlib.contextmanager
def replace_together(folder: str | os.PathLike, expected_bytes: int | None = None) -> Iterator[Path]:
    """Build entries of ``folder`` aside, then move them all into place as one change.

    Yields an empty folder inside ``folder`` (``.tmp-together.*``). Each entry the block creates
    directly in it (``report.json``, ``grids/``) replaces the entry of that name in ``folder``,
    a folder as a whole (its old files do not survive); other entries of ``folder`` are left
    alone. An exception or Ctrl-C inside the block leaves ``folder`` as it was (the build is
    removed). Once the block is done a journal is written and the entries are moved, with
    a first Ctrl-C waiting for those few renames (a stop point of :mod:`morph.interrupts`); a second
    Ctrl-C, or a process killed during them, leaves the journal,
    and the next :func:`replace_together` (or :func:`finish_interrupted_swaps`) on ``folder``
    finishes the move, so the folder never keeps a mix of old and new entries.
    ``expected_bytes``: about how large the build will be, for the message of a full disk.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    finish_interrupted_swaps(folder)
    holder: list[Path] = []
    with _full_disk_guard(folder, holder, expected_bytes):
        aside = Path(tempfile.mkdtemp(prefix=_TOGETHER, dir=folder))
        holder.append(aside)
        yield aside
        output_mode(aside)
        entries = sorted(entry.name for entry in aside.iterdir())
        write_json(aside / _JOURNAL, {"entries": entries})
    with stop_point() as point:  # a first Ctrl-C waits for the few renames; a second leaves the journal
        _swap_in(folder, aside)
    point.check()
