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
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from .atomic import atomic_directory
from .errors import OutputExistsError

__all__ = ["MARKER_NAME", "FolderKind", "mark_folder", "check_replaceable", "replace_folder",
           "remove_owned_folder", "record_owned_file", "marker_kind"]

MARKER_NAME = ".morph-folder"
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
    """

    name: str
    patterns: tuple[str, ...]
    legacy_proof: str = ""
    what: str = "folder"


def _match(parts: list[str], pattern: list[str]) -> bool:
    if not pattern:
        return not parts
    if pattern[0] == "**":
        return any(_match(parts[i:], pattern[1:]) for i in range(len(parts) + 1))
    return bool(parts) and fnmatch.fnmatchcase(parts[0], pattern[0]) and _match(parts[1:], pattern[1:])


def _allowed(relative: str, kind: FolderKind, listed: set[str] | None) -> bool:
    parts = relative.split("/")
    if relative == MARKER_NAME or parts[-1].startswith((".tmp-", ".old-")):
        return True  # the marker, and leftovers of interrupted atomic writes
    if listed is not None:
        return relative in listed
    return any(_match(parts, pattern.split("/")) for pattern in kind.patterns)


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
    if kind is not None and kind.legacy_proof and (folder / kind.legacy_proof).is_file():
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
    if not any(folder.iterdir()):
        return
    marker = _read_marker(folder)
    if marker is None:
        if not kind.legacy_proof or not (folder / kind.legacy_proof).is_file():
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
    """Delete ``folder`` after :func:`check_replaceable` (which raises instead when it is not morph's)."""
    folder = Path(folder)
    check_replaceable(folder, kind)
    if folder.is_dir():
        shutil.rmtree(folder)


def _all_files(folder: Path) -> list[str]:
    """Every file under ``folder`` but its own marker (a morph folder nested inside keeps its marker listed)."""
    return [p.relative_to(folder).as_posix() for p in folder.rglob("*")
            if p.is_file() and p.relative_to(folder).as_posix() != MARKER_NAME]


@contextlib.contextmanager
def replace_folder(folder: str | os.PathLike, kind: FolderKind, overwrite: bool = False,
                   expected_bytes: int | None = None) -> Iterator[Path]:
    """Build a whole ``kind`` folder under a temporary name (marked first), then move it into place.

    An existing ``folder`` is an ``OutputExistsError`` without ``overwrite``, and with it unless
    :func:`check_replaceable` allows it; it is checked before the body runs (nothing is built
    for a refusal) and removed only after the new folder is complete. ``expected_bytes``: about
    how large the folder will be, for the message of a full disk (``morph.atomic``).
    """
    folder = Path(folder)
    if folder.exists() and not overwrite:
        raise OutputExistsError(f"output folder {folder} exists; pass --overwrite to replace it or choose "
                                f"another output folder")
    check_replaceable(folder, kind)
    if not folder.name:
        raise OutputExistsError(f"{folder} cannot be an output folder; choose a new folder")

    def finish(tmp: Path) -> None:
        mark_folder(tmp, kind, _all_files(tmp))
        if folder.exists():
            check_replaceable(folder, kind)  # again: the user may have added files meanwhile

    with atomic_directory(folder, overwrite=True, before_swap=finish, expected_bytes=expected_bytes) as tmp:
        mark_folder(tmp, kind)
        yield tmp
