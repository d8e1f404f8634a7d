"""Motion files, each sniffed and read once: their format, SHA-256 and parsed content in one object.

``morph animate`` needs three things of a motion file before it poses anything: its format (a
``.json`` is a walk cycle or an FK pose by its top-level keys), whether it moves a skeleton (a
glTF file may animate only morph targets) and its SHA-256 (for ``animation.json``). The readers
of :mod:`morph.animation` then need its content. :func:`read_motion_file` reads the file's bytes
once and returns all of it as a :class:`MotionFile`, which every reader takes in place of a path
(given a path, a reader calls :func:`read_motion_file` itself), so no file is opened twice.

Formats and their content:

* ``bvh``: ``.bvh`` motion capture; the text (UTF-8, a byte-order mark skipped).
* ``gltf``: ``.glb``/``.gltf``; a ``pygltflib.GLTF2`` with its buffers checked and loaded
  (:func:`morph.io.gltf.parse_gltf`).
* ``livelink``: Live Link Face ``.csv``; ``[(line number, fields)]`` of its non-blank rows.
* ``mpfb_walk``: MPFB2 walk-cycle ``.json`` (an object with ``animation_data``); the object.
* ``mpfb_pose``: anny's MPFB2 FK pose ``.json`` (any other object); the object.

Parsing the content into motion (joints, rotations, F-curves, retargeting) is the readers' work,
not this module's. Every failure is an :class:`~morph.errors.InputFileError` naming the file and
the fix.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputFileError

__all__ = ["MotionFile", "read_motion_file", "as_motion_file", "MOTION_FORMATS", "SKELETAL_FORMATS"]

#: format key -> what it is (the keys of ``morph.animation.readers.READERS``)
MOTION_FORMATS = {
    "bvh": "BVH motion capture",
    "mpfb_walk": "MPFB2 walk cycle",
    "mpfb_pose": "MPFB2 FK pose",
    "gltf": "glTF animation",
    "livelink": "Live Link Face CSV",
}
#: formats that carry only skeletal motion (a glTF file may carry skeletal motion, morph-target weights or both)
SKELETAL_FORMATS = ("bvh", "mpfb_walk", "mpfb_pose")
_SUFFIXES = {".bvh": "bvh", ".glb": "gltf", ".gltf": "gltf", ".csv": "livelink", ".json": "json"}
#: what a JSON reader calls its file in messages
_JSON_KINDS = {"mpfb_walk": "walk cycle", "mpfb_pose": "FK pose"}


@dataclass(frozen=True, eq=False)
class MotionFile:
    """One motion file, read: ``path``, ``format`` (a key of :data:`MOTION_FORMATS`), ``sha256`` of its
    bytes (hex) and ``content``, parsed as the module's table says."""

    path: Path
    format: str
    content: Any
    sha256: str

    @property
    def moves_skeleton(self) -> bool:
        """Whether the file carries skeletal motion (a glTF file: whether its animations move nodes)."""
        if self.format == "gltf":
            from .gltf import moves_nodes

            return moves_nodes(self.content)
        return self.format in SKELETAL_FORMATS


def _suffix_format(path: Path) -> str:
    """The format the suffix says (``"json"``: one of the JSON formats, known once it is parsed)."""
    fmt = _SUFFIXES.get(path.suffix.lower())
    if fmt is None:
        raise InputFileError(f"{path}: unknown motion format {path.suffix.lower()!r}; morph reads .bvh, .glb/.gltf, "
                             f"Live Link Face .csv, MPFB2 walk-cycle and FK-pose .json")
    return fmt


def _read_bytes(path: Path, fmt: str) -> bytes:
    try:
        return path.read_bytes()
    except OSError as error:
        reason = error.strerror or error
        if fmt == "bvh":
            raise InputFileError(f"{path}: cannot read the BVH file ({reason}); check the path") from None
        if fmt == "livelink":
            raise InputFileError(f"{path}: cannot be read ({reason}); give a readable Live Link Face CSV") from None
        if fmt == "json":
            raise InputFileError(f"{path}: not a readable JSON motion file ({error}); give an MPFB2 walk cycle "
                                 f"or an anny FK pose file") from None
        if fmt in _JSON_KINDS:
            kind = _JSON_KINDS[fmt]
            raise InputFileError(f"{path}: not a readable {kind} JSON file ({error}); give an MPFB2 {kind} file") \
                from None
        raise InputFileError(f"{path}: cannot read the glTF file ({reason}); check the path") from None


def _csv_rows(path: Path, data: bytes) -> list[tuple[int, list[str]]]:
    """(line number, fields) of every non-blank line of a CSV file's bytes."""
    try:
        reader = csv.reader(io.StringIO(data.decode("utf-8-sig"), newline=""))
        return [(reader.line_num, [field.strip() for field in row]) for row in reader
                if any(field.strip() for field in row)]
    except (UnicodeDecodeError, csv.Error) as error:
        raise InputFileError(f"{path}: not a text CSV file ({error}); export the recording from "
                             f"Live Link Face as CSV") from None


def _json_object(path: Path, data: bytes, fmt: str) -> tuple[str, dict]:
    """(format, object) of a JSON motion file: sniffed by its top-level keys unless ``fmt`` names one."""
    kind = _JSON_KINDS.get(fmt)
    try:
        parsed = json.loads(data.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        if kind:
            raise InputFileError(f"{path}: not a readable {kind} JSON file ({error}); give an MPFB2 {kind} file") \
                from None
        raise InputFileError(f"{path}: not a readable JSON motion file ({error}); give an MPFB2 walk cycle "
                             f"or an anny FK pose file") from None
    if not isinstance(parsed, dict):
        if kind:
            raise InputFileError(f"{path}: the top level must be a JSON object; give an MPFB2 {kind} file")
        shape = {list: "a list", str: "a string", bool: "true/false", type(None): "null"}.get(type(parsed), "a number")
        raise InputFileError(f"{path}: this JSON file holds {shape} at its top level, but a motion .json is one "
                             f"object: an MPFB2 walk cycle ({{\"animation_data\": …}}) or an anny FK pose "
                             f"({{\"bone name\": rotation, …}}); give such a file, or a .bvh, .glb/.gltf or "
                             f"Live Link Face .csv")
    if kind:
        return fmt, parsed
    return ("mpfb_walk" if "animation_data" in parsed else "mpfb_pose"), parsed


def read_motion_file(path: str | Path, fmt: str | None = None) -> MotionFile:
    """Read motion file ``path`` once: sniff its format (by suffix; a ``.json`` by its top-level keys) unless
    ``fmt`` (a key of :data:`MOTION_FORMATS`) says it, hash its bytes and parse them (module docstring)."""
    path = Path(path)
    if fmt is not None and fmt not in MOTION_FORMATS:
        raise ValueError(f"motion format {fmt!r} is not one of {sorted(MOTION_FORMATS)}")
    wanted = fmt or _suffix_format(path)
    data = _read_bytes(path, wanted)
    sha256 = hashlib.sha256(data).hexdigest()
    if wanted == "bvh":
        # utf-8-sig: a byte-order mark (Windows editors write one) is skipped, as the CSV reader does
        return MotionFile(path, "bvh", data.decode("utf-8-sig", errors="replace"), sha256)
    if wanted == "livelink":
        return MotionFile(path, "livelink", _csv_rows(path, data), sha256)
    if wanted == "gltf":
        from .gltf import parse_gltf

        return MotionFile(path, "gltf", parse_gltf(path, data), sha256)
    found, parsed = _json_object(path, data, wanted)
    return MotionFile(path, found, parsed, sha256)


def as_motion_file(source: str | Path | MotionFile, fmt: str) -> MotionFile:
    """``source`` as a :class:`MotionFile` of format ``fmt``: read (as ``fmt``) when it is a path;
    ``InputFileError`` when it is a file read as another format."""
    if not isinstance(source, MotionFile):
        return read_motion_file(source, fmt)
    if source.format != fmt:
        raise InputFileError(f"{source.path} was read as {MOTION_FORMATS[source.format]}, not as "
                             f"{MOTION_FORMATS[fmt]}; give it to the reader of its format")
    return source
