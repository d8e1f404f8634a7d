"""Folders morph owns: the one rule every ``--overwrite`` follows.

A folder morph creates (a run folder, ``morph dev tiny-models``, ``morph metric export-clip``)
gets a marker file, ``.morph-folder``, before anything else is written in it::

    {"format": "morph-folder", "kind": "run", "files": [...]}

``files`` (optional) lists every file written, once a writer knows them all (folders built
whole by :func:`replace_folder`). Replacing a folder is allowed only when

* it carries the marker of the same kind (or, for folders from before markers existed, it
  holds the file that kind always writes, e.g. ``config.yaml`` of a run), and
* every file in it, at any depth, is one that kind writes: one the marker's ``files`` lists,
  or, when the marker has no list (a run, written step by step), one the kind's glob patterns
  match.

Otherwise :func:`check_replaceable` raises ``OutputExistsError`` listing what would have been
deleted, so a user's ``notes.txt`` or ``textures/my_hand_painted.png`` is never lost.

One writer per folder: every command that writes an owned folder first claims it with
:func:`claim_folder`, which holds an exclusive lock on ``FOLDER/.morph-lock`` for as long as the
command writes (see its docstring). :func:`replace_folder` claims for its callers.

The overwrite rule, the same for every command that writes (see ``docs/guides/files.md``): an
existing file or folder morph did not make is refused without ``--overwrite``, and even with it
nothing is deleted that morph does not write there. Three shapes of output follow it:

* a folder built whole (``edit``, ``animate``, ``dev tiny-models``): :func:`replace_folder`;
* a folder a command adds its own files to and re-enters on a re-run (``batch``, ``eval``):
  :func:`claim_output_folder`, with the report swapped in whole by
  :func:`morph.atomic.replace_together`;
* one file (``vrm``, ``render -o``, ``score --json``, ``prior build``, ``bench --json``):
  :func:`claim_file`, which also makes two writers of one path exclusive.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import fnmatch
import json
import os
import shutil
import socket
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterator

from .atomic import atomic_directory, never_replace
from .errors import FolderInUseError, OutputExistsError, OutputPathError
from .interrupts import undo_on_stop

__all__ = ["MARKER_NAME", "LOCK_NAME", "FolderKind", "FolderClaim", "claim_folder", "is_occupied",
           "check_output_path", "check_output_file", "kind_holds", "mark_folder", "check_replaceable", "replace_folder",
           "remove_owned_folder", "record_owned_file", "marker_kind",
           "claim_file", "file_lock_path", "claim_output_folder", "check_output_folder"]

MARKER_NAME = ".morph-folder"
#: the lock file of :func:`claim_folder`; it exists only while a command writes the folder
LOCK_NAME = ".morph-lock"
_FORMAT = "morph-folder"
_SHOWN = 5  # foreign files named in a refusal


@dataclass(frozen=True)
class FolderKind:
    """What one kind of morph folder may hold.

    Attributes:
        name: the marker's ``kind`` ("run", "tiny-models", "clip-onnx").
        patterns: POSIX paths relative to the folder, with ``*``/``?`` inside a segment and
            ``**`` for any number of segments (``textures/albedo.*.png``, ``sd15/**``).
        legacy_proof: a file that an unmarked folder from an earlier morph must hold to count
            as morph's (empty: unmarked folders are never replaced).
        what: how messages name the folder ("run folder").
        legacy_test: when the proof file's name alone proves nothing (a user may have an
            ``index.jsonl`` of their own), a test of its content (path -> bool).
    """

    name: str
    patterns: tuple[str, ...]
    legacy_proof: str = ""
    what: str = "folder"
    legacy_test: Callable[[Path], bool] | None = None

    def is_legacy(self, folder: Path) -> bool:
        """Whether the unmarked ``folder`` is one an earlier morph made as this kind (its ``legacy_proof``)."""
        if not self.legacy_proof or not (folder / self.legacy_proof).is_file():
            return False
        try:
            return self.legacy_test is None or bool(self.legacy_test(folder / self.legacy_proof))
        except (OSError, ValueError):
            return False


def _match(parts: list[str], pattern: list[str]) -> bool:
    if not pattern:
        return not parts
    if pattern[0] == "**":
        return any(_match(parts[i:], pattern[1:]) for i in range(len(parts) + 1))
    return bool(parts) and fnmatch.fnmatchcase(parts[0], pattern[0]) and _match(parts[1:], pattern[1:])


def _allowed(relative: str, kind: FolderKind, listed: set[str] | None) -> bool:
    parts = relative.split("/")
    if relative in (MARKER_NAME, LOCK_NAME) or parts[-1].startswith((".tmp-", ".old-")):
        return True  # the marker, the lock, and leftovers of interrupted atomic writes
    if listed is not None:
        return relative in listed
    return any(_match(parts, pattern.split("/")) for pattern in kind.patterns)


def kind_holds(kind: FolderKind, relative: str) -> bool:
    """Whether ``relative`` (a POSIX path inside the folder) is a file ``kind`` writes (its patterns)."""
    return _allowed(relative, kind, None)


def _read_marker(folder: Path) -> dict | None:
    try:
        data = json.loads((folder / MARKER_NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == _FORMAT else None


def marker_kind(folder: str | os.PathLike, kind: FolderKind | None = None) -> str | None:
    """The ``kind`` of morph folder ``folder`` is (its marker's), or None when morph did not make it.

    With ``kind``, an unmarked folder from before markers counts as that kind when it holds the
    kind's ``legacy_proof`` file.
    """
    folder = Path(folder)
    marker = _read_marker(folder) if folder.is_dir() else None
    if marker is not None:
        return str(marker.get("kind"))
    if kind is not None and folder.is_dir() and kind.is_legacy(folder):
        return kind.name
    return None


def mark_folder(folder: str | os.PathLike, kind: FolderKind, files: list[str] | None = None) -> Path:
    """Create ``folder`` if needed and write its marker (first, before any output)."""
    from .atomic import write_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    document: dict = {"format": _FORMAT, "kind": kind.name}
    if files is not None:
        document["files"] = sorted(files)
    return write_json(folder / MARKER_NAME, document)


def record_owned_file(folder: str | os.PathLike, relative: str) -> None:
    """Add ``relative`` to the marker's ``files`` list, when it has one (a file morph wrote later)."""
    folder = Path(folder)
    marker = _read_marker(folder)
    if marker is None or not isinstance(marker.get("files"), list):
        return
    kind = FolderKind(str(marker.get("kind")), ())
    mark_folder(folder, kind, sorted(set(marker["files"]) | {Path(relative).as_posix()}))


def _foreign_files(folder: Path, kind: FolderKind | None, listed: set[str] | None) -> list[str]:
    """Up to a few files (relative POSIX paths) in ``folder`` that ``kind`` never writes (None: any); stops early."""
    foreign = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        dirs.sort()
        base = Path(root).relative_to(folder)
        for name in sorted(files) + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            relative = (base / name).as_posix()
            if relative == LOCK_NAME:
                continue  # the claim's own lock, not a file anyone would lose
            if kind is None or os.path.islink(os.path.join(root, name)) or not _allowed(relative, kind, listed):
                foreign.append(relative)
                if len(foreign) > _SHOWN:
                    return foreign
    return foreign


def _refuse(folder: Path, kind: FolderKind, reason: str, foreign: list[str]) -> OutputExistsError:
    shown = ", ".join(foreign[:_SHOWN]) + (", …" if len(foreign) > _SHOWN else "")
    listing = f"; it would have deleted {shown}" if foreign else ""
    return OutputExistsError(f"refusing to replace {folder} with --overwrite: {reason}{listing}. Move those "
                             f"files away or choose another output folder")


def check_replaceable(folder: str | os.PathLike, kind: FolderKind) -> None:
    """Raise ``OutputExistsError`` unless ``folder`` may be deleted and rewritten as ``kind``.

    A missing or empty folder is always replaceable.
    """
    folder = Path(folder)
    if not folder.exists() and not folder.is_symlink():
        return
    if folder.is_symlink() or not folder.is_dir():
        raise OutputExistsError(f"output {folder} exists and is not a folder; choose another output folder")
    resolved = folder.resolve()
    if resolved == Path(resolved.anchor) or resolved in (Path.home().resolve(), *Path.cwd().resolve().parents,
                                                         Path.cwd().resolve()):
        raise OutputExistsError(f"refusing to replace {folder} with --overwrite: it is the root, your home or "
                                f"the current folder (or holds it); choose a new output folder")
    if not is_occupied(folder):
        return
    marker = _read_marker(folder)
    if marker is None:
        if not kind.is_legacy(folder):
            raise _refuse(folder, kind, f"morph did not create it (no {MARKER_NAME} marker)",
                          _foreign_files(folder, None, None))
        listed = None
    elif marker.get("kind") != kind.name:
        raise _refuse(folder, kind, f"it is a morph {marker.get('kind')!r} folder, not a {kind.what}", [])
    else:
        files = marker.get("files")
        listed = set(files) if isinstance(files, list) else None
    foreign = _foreign_files(folder, kind, listed)
    if foreign:
        raise _refuse(folder, kind, f"it holds files morph does not write in a {kind.what}", foreign)


def remove_owned_folder(folder: str | os.PathLike, kind: FolderKind) -> None:
    """Delete ``folder`` after :func:`check_replaceable` (which raises instead when it is not morph's).

    A folder claimed by :func:`claim_folder` keeps its lock file (and so stays claimed): only
    its other contents are deleted.
    """
    folder = Path(folder)
    check_replaceable(folder, kind)
    if not folder.is_dir():
        return
    if not (folder / LOCK_NAME).exists():
        shutil.rmtree(folder)
        return
    for entry in folder.iterdir():
        if entry.name == LOCK_NAME:
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _all_files(folder: Path) -> list[str]:
    """Every file under ``folder`` but its own marker and any lock (a morph folder nested inside keeps its marker)."""
    return [p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and p.relative_to(folder).as_posix() != MARKER_NAME and p.name != LOCK_NAME]


@contextlib.contextmanager
def replace_folder(folder: str | os.PathLike, kind: FolderKind, overwrite: bool = False,
                   command: str = "", expected_bytes: int | None = None) -> Iterator[Path]:
    """Build a whole ``kind`` folder under a temporary name (marked first), then move it into place.

    ``folder`` is claimed (:func:`claim_folder`, ``command`` names the holder in a refusal) for
    the whole block. An existing ``folder`` is an ``OutputExistsError`` without ``overwrite``,
    and with it unless :func:`check_replaceable` allows it; it is checked (under the claim)
    before the body runs, so nothing is built for a refusal, and removed only after the new
    folder is complete. ``expected_bytes``: about how large the folder will be, for the message
    of a full disk (``morph.atomic``).
    """
    folder = Path(folder)
    if not folder.name:
        raise OutputExistsError(f"{folder} cannot be an output folder; choose a new folder")
    if folder.exists() and not folder.is_symlink() and not folder.is_dir():
        check_replaceable(folder, kind)  # a file: refused before a lock is tried inside it
    with claim_folder(folder, command or f"morph (writing a {kind.what})") as claim:
        if claim.existed() and not overwrite:
            raise OutputExistsError(f"output folder {folder} exists; pass --overwrite to replace it or choose "
                                    f"another output folder")
        check_replaceable(folder, kind)

        def finish(tmp: Path) -> None:
            mark_folder(tmp, kind, _all_files(tmp))
            if is_occupied(folder):
                check_replaceable(folder, kind)  # again: the user may have added files meanwhile

        with atomic_directory(folder, overwrite=True, before_swap=finish, expected_bytes=expected_bytes) as tmp:
            mark_folder(tmp, kind)
            yield tmp


# --- one writer per folder -------------------------------------------------------------------

#: errno values of file systems without ``flock`` (some network mounts): the lock falls back to
#: the holder's pid, checked on this host only
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}
_PSEUDO_ROOTS = (Path("/proc"), Path("/sys"))


@dataclass
class FolderClaim:
    """A folder held by :func:`claim_folder`.

    ``created``: the claim made it (it did not exist); ``found_lock``: it held the lock file of
    an earlier holder that is gone (a killed command). A nested claim reports the outer one's.
    """

    folder: Path
    created: bool
    found_lock: bool = False

    def occupied(self) -> bool:
        """Whether the folder holds anything besides the lock (:func:`is_occupied`)."""
        return is_occupied(self.folder)

    def existed(self) -> bool:
        """Whether the folder was there before the claim; one holding only a dead command's lock was not."""
        return not self.created and (self.occupied() or not self.found_lock)


@dataclass
class _Held:
    fd: int
    count: int
    created: list[Path]
    found_lock: bool


_held: dict[str, _Held] = {}  # folders this process holds, so a nested claim of the same folder is allowed


def is_occupied(folder: str | os.PathLike) -> bool:
    """True when ``folder`` exists and holds an entry other than the lock file (a file counts as occupied)."""
    folder = Path(folder)
    if not folder.is_dir():
        return folder.exists() or folder.is_symlink()
    return any(entry.name != LOCK_NAME for entry in folder.iterdir())


def _unwritable(path: Path, exc: OSError | None, what: str) -> OutputPathError:
    reason = {errno.ENOTDIR: "a part of the path is a file, not a folder",
              errno.EEXIST: "it is a file, not a folder",
              errno.EROFS: "the file system is read-only",
              errno.EACCES: "permission denied", errno.EPERM: "permission denied",
              errno.ENOENT: "that place cannot hold files"}.get(exc.errno if exc else None,
                                                               exc.strerror if exc and exc.strerror else "")
    return OutputPathError(f"cannot write {what} {path}: {reason or 'not a writable place'}; choose another "
                           f"output path (-o) in a folder you can write to")


def check_output_path(path: str | os.PathLike, what: str = "output folder") -> list[Path]:
    """Fail at once (``OutputPathError``) when folder ``path`` cannot be created and written.

    The one check where output paths enter, run before anything loads: a file on the way
    (``-o notes.txt/run``), a read-only folder, a pseudo file system (``/proc``, ``/sys``).
    Returns the missing folders, outermost first (they are created by :func:`claim_folder`).
    """
    path = Path(os.path.abspath(path))
    for root in _PSEUDO_ROOTS:
        if path == root or root in path.parents:
            raise OutputPathError(f"cannot write {what} {path}: {root} is a system file system, not a place for "
                                  f"outputs; choose another output path (-o)")
    missing = []
    probe = path
    while not probe.exists() and not probe.is_symlink():
        missing.append(probe)
        probe = probe.parent
    if not probe.is_dir():
        on_the_way = "it is a file" if probe == path else f"{probe} on the way is a file"
        raise OutputPathError(f"cannot write {what} {path}: {on_the_way}, not a folder; check the path, or choose "
                              f"another output path (-o)")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise _unwritable(path, OSError(errno.EACCES, os.strerror(errno.EACCES)), what)
    return list(reversed(missing))


def check_output_file(path: str | os.PathLike, overwrite: bool, option: str = "-o", noun: str = "file",
                      example: str = "turntable.png") -> Path:
    """An output file's path, checked before any work: its folder must be writable (see
    :func:`check_output_path`); an existing file is an ``OutputExistsError`` unless ``overwrite``,
    and a folder always is."""
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f"{option} {path} is a folder; name the {noun} to write, e.g. "
                                f"{option} {path / example}")
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists; pass --overwrite to replace it, or choose another {option}")
    check_output_path(path.parent, "output file in")
    return path


def _holder_text(text: str) -> str:
    """What a lock file says about its holder, in words: ``morph run (pid 12 on host, since …)``."""
    try:
        data = json.loads(text)
    except ValueError:
        return text.strip()[:120] or "another process"
    if not isinstance(data, dict):
        return "another process"
    return (f"{data.get('command', 'morph')} (pid {data.get('pid', '?')} on {data.get('host', '?')}, "
            f"since {data.get('since', '?')})")


def _holder_alive(text: str) -> bool:
    """For file systems without ``flock``: whether the recorded holder still runs (unknowable on another host)."""
    try:
        data = json.loads(text)
        pid, host = int(data["pid"]), str(data["host"])
    except (ValueError, KeyError, TypeError):
        return False
    if host != socket.gethostname():
        return True
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _refuse_in_use(folder: Path, text: str, by_pid: bool = False, lock: Path | None = None,
                   what: str = "output folder") -> FolderInUseError:
    gone = f" (if it is no longer running, delete {lock or folder / LOCK_NAME})" if by_pid else ""
    return FolderInUseError(f"{what} {folder} is in use: {_holder_text(text)} is writing to it; wait for "
                            f"it to finish{gone}, or choose another {what} (-o)")


def _lock(folder: Path, path: Path, what: str = "output folder") -> tuple[int, str]:
    """Open and lock ``path`` (the lock of ``folder``, or of an output file); returns (fd, what it said
    before: the previous holder, or "")."""
    for _ in range(20):  # retried only when a releasing holder unlinked the file between open and lock
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise _refuse_in_use(folder, os.pread(fd, 4096, 0).decode("utf-8", "replace"), lock=path,
                                     what=what) from None
            except OSError as exc:
                if exc.errno not in _NO_FLOCK:
                    raise
                before = os.pread(fd, 4096, 0).decode("utf-8", "replace")
                if before.strip() and _holder_alive(before):
                    raise _refuse_in_use(folder, before, by_pid=True, lock=path, what=what) from None
                return fd, before
            try:
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fd, os.pread(fd, 4096, 0).decode("utf-8", "replace")
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)
    raise FolderInUseError(f"{what} {folder} is in use: its lock keeps changing hands; wait for the other "
                           f"morph commands to finish, or choose another {what} (-o)")


def _notice(text: str) -> None:
    print(f"notice: {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def claim_folder(folder: str | os.PathLike, command: str = "morph",
                 notice: Callable[[str], None] | None = None) -> Iterator[FolderClaim]:
    """Hold ``folder`` (created if needed) for one writer for the duration of the block.

    Every command that writes an owned folder (a run, ``edit``, ``swap-texture``, ``batch``,
    ``dev tiny-models``, ``metric export-clip``, …) enters this before anything loads, and does
    its existence and ``--overwrite`` checks inside it (:meth:`FolderClaim.occupied`), so that
    two commands started together cannot both pass them::

        with claim_folder(out, "morph animate") as claim:
            if claim.occupied() and not overwrite:
                raise OutputExistsError(...)
            ...  # load models, write files

    (:func:`replace_folder` does this for folders built whole.) The claim is an exclusive
    ``flock`` on ``FOLDER/.morph-lock``, which records the holder (command, pid, host, since
    when). A second writer gets ``FolderInUseError`` at once, one line naming the folder and the
    holder. The operating system releases the lock when its process dies, however it dies, so a
    lock file left by a killed process is taken over with a notice (``notice``, default: a line
    on stderr). On file systems without ``flock`` the recorded pid decides (a live pid on this
    host, or any holder on another host, refuses). Claims nest within one process. On leaving,
    the lock file is removed, and so are the folders the claim created if they are still empty
    (a command that failed early leaves nothing behind). Bad paths (a file on the way, a
    read-only folder, ``/proc``) are ``OutputPathError`` before anything is created
    (:func:`check_output_path`).
    """
    folder = Path(folder)
    key = os.path.abspath(folder)
    held = _held.get(key)
    if held is not None:
        held.count += 1
        try:
            yield FolderClaim(folder, created=bool(held.created), found_lock=held.found_lock)
        finally:
            held.count -= 1
        return
    missing = check_output_path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, before = _lock(folder, folder / LOCK_NAME)
    except OSError as exc:
        if isinstance(exc, (FolderInUseError, OutputPathError)):
            raise
        for made in reversed(missing):
            with contextlib.suppress(OSError):
                made.rmdir()
        raise _unwritable(folder, exc, "output folder") from exc
    _record_holder(fd, folder, before, command, notice)
    _held[key] = _Held(fd, 1, missing, bool(before.strip()))
    try:
        with undo_on_stop(lambda: _release(folder / LOCK_NAME, fd, missing)):  # a second Ctrl-C leaves no lock file
            yield FolderClaim(folder, created=bool(missing), found_lock=bool(before.strip()))
    finally:
        del _held[key]
        _release(folder / LOCK_NAME, fd, missing)


def _record_holder(fd: int, held: Path, before: str, command: str, notice: Callable[[str], None] | None) -> None:
    """Write this process into the lock file ``fd`` (of ``held``), after a notice when it takes over a dead holder's."""
    if before.strip():
        (notice or _notice)(f"taking over the lock of {held} left by {_holder_text(before)}, which is no "
                            f"longer running")
    record = {"command": command, "pid": os.getpid(), "host": socket.gethostname(),
              "since": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    os.ftruncate(fd, 0)
    os.pwrite(fd, (json.dumps(record) + "\n").encode("utf-8"), 0)


def _release(path: Path, fd: int, created: list[Path]) -> None:
    """Remove the lock file ``path`` (if still the one ``fd`` holds), close it, remove the empty ``created`` folders."""
    try:
        if os.stat(path).st_ino == os.fstat(fd).st_ino:
            os.ftruncate(fd, 0)  # whoever opened it meanwhile sees no holder, retries and locks a new file
            path.unlink()
    except FileNotFoundError:
        pass  # the folder was replaced as a whole (replace_folder) or deleted
    finally:
        os.close(fd)
    for made in reversed(created):
        with contextlib.suppress(OSError):
            made.rmdir()  # only while empty


# --- one writer per output file ---------------------------------------------------------------

#: the lock of output file NAME is ``.NAME.morph-lock`` beside it, there only while a command writes it
FILE_LOCK_SUFFIX = ".morph-lock"


def file_lock_path(path: str | os.PathLike) -> Path:
    """The lock file :func:`claim_file` holds for output file ``path``."""
    path = Path(path)
    return path.with_name(f".{path.name}{FILE_LOCK_SUFFIX}")


@contextlib.contextmanager
def claim_file(path: str | os.PathLike, command: str, overwrite: bool = False, option: str = "-o",
               noun: str = "file", example: str = "turntable.png",
               notice: Callable[[str], None] | None = None) -> Iterator[Path]:
    """Hold output file ``path`` for one writer from before any work until it is written.

    Refuses at once (:func:`check_output_file`): a folder at ``path``; an existing file without
    ``overwrite`` (``OutputExistsError`` naming the path and ``--overwrite``); a folder that
    cannot hold it. Then takes an exclusive lock on ``.NAME.morph-lock`` beside it, as
    :func:`claim_folder` does for folders (a second writer gets ``FolderInUseError`` naming the
    holder), and checks again under the lock, so that of two commands started together exactly
    one writes: the other is refused as in use, or, once the first has finished, because the
    file exists. The writer itself writes atomically (``morph.atomic``); without ``overwrite``
    its final step creates the file (:func:`morph.atomic.never_replace`), so a file another
    program put there during the work is kept and the command fails naming it. Use::

        with claim_file(output, "morph vrm", overwrite) as path:
            ...  # load, build
            write_vrm(path, ...)
    """
    path = check_output_file(path, overwrite, option, noun, example)
    missing = check_output_path(path.parent, "output file in")
    lock = file_lock_path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, before = _lock(path, lock, what="output file")
    except OSError as exc:
        if isinstance(exc, (FolderInUseError, OutputPathError)):
            raise
        for made in reversed(missing):
            with contextlib.suppress(OSError):
                made.rmdir()
        raise _unwritable(path.parent, exc, "output file in") from exc
    try:
        _record_holder(fd, path, before, command, notice)
        check_output_file(path, overwrite, option, noun, example)  # again: another writer may just have finished
        with contextlib.nullcontext() if overwrite else never_replace(path):  # a file that appears meanwhile is kept
            yield path
    finally:
        _release(lock, fd, missing)


# --- folders a command adds its files to ------------------------------------------------------

@contextlib.contextmanager
def claim_output_folder(folder: str | os.PathLike, kind: FolderKind, overwrite: bool = False,
                        command: str = "morph", outputs: str = "") -> Iterator[bool]:
    """Claim a folder a command writes its own files into and re-enters on a re-run (``batch``, ``eval``).

    Under :func:`claim_folder`: an occupied folder that morph did not make as ``kind`` (no
    marker of it, and not an earlier morph's, :meth:`FolderKind.is_legacy`) is refused without
    ``overwrite``, naming the folder and the flag; a morph folder of another kind is refused
    always. Then the folder gets ``kind``'s marker. ``outputs`` names, for the message, what the
    command writes there (``--overwrite`` replaces those, each as a whole, and keeps every other
    file). Yields True when the folder is new to ``kind`` (was empty or not morph's), so that a
    log the command appends to (``index.jsonl``) starts afresh instead of extending the user's.
    """
    folder = Path(folder)
    check_output_folder(folder, kind, overwrite, outputs)  # before the lock is tried inside a file
    with claim_folder(folder, command):
        fresh = check_output_folder(folder, kind, overwrite, outputs)  # again, under the claim
        if _read_marker(folder) is None:
            mark_folder(folder, kind)
        yield fresh


def check_output_folder(folder: str | os.PathLike, kind: FolderKind, overwrite: bool = False,
                        outputs: str = "") -> bool:
    """The refusals of :func:`claim_output_folder`, without the claim: for a command to fail in a
    second, before it loads anything. Returns whether the folder is new to ``kind``."""
    folder = Path(folder)
    if folder.is_symlink() and not folder.is_dir() or folder.exists() and not folder.is_dir():
        raise OutputExistsError(f"output {folder} exists and is not a folder; choose another output folder (-o)")
    if not is_occupied(folder):
        return True
    found = marker_kind(folder, kind)
    if found is not None and found != kind.name:
        raise OutputExistsError(f"output folder {folder} is a morph {found!r} folder, not a {kind.what}; "
                                f"choose another output folder (-o)")
    if found is None and not overwrite:
        what = f" ({outputs})" if outputs else ""
        raise OutputExistsError(f"output folder {folder} exists and morph did not make it (no {MARKER_NAME} "
                                f"marker); pass --overwrite to write the {kind.what}'s files{what} into it, "
                                f"keeping your other files, or choose another output folder (-o)")
    return found is None
