"""Read a binding file: MakeHuman's ``.mhclo`` (clothes, hair, brows, lashes, teeth, tongue) and ``.proxy``
(alternative body topologies), which tie every vertex of a layer mesh to a template ("base mesh").

The format, as MPFB2 documents it (``docs/fileformats/mhclo.md``) and reads it
(``src/mpfb/entities/clothes/mhclo.py``, ``Mhclo.load``; MakeHuman 1.x ``proxy.py`` reads the same):

* header lines ``KEY VALUE…``: ``basemesh`` (the template's name, e.g. ``hm08``), ``name``, ``uuid``,
  ``tag`` (repeatable), ``obj_file`` (the layer's mesh beside the file), ``material``, ``z_depth``
  (draw order), ``x_scale``/``y_scale``/``z_scale A B D`` (two template vertices and a reference
  distance per axis, see :mod:`morph.layers.fit`), ``description``, ``max_pole``,
  ``vertexboneweights_file``; ``#`` lines are comments (``# author``/``# license`` are kept);
* ``verts 0`` starts one line per layer vertex, in the mesh's vertex order, either
  ``i j k wi wj wk dx dy dz`` (a weighted point of three template vertices plus an offset) or a single
  ``i`` (the vertex follows template vertex ``i``: weights ``1 0 0``, offset 0);
* ``delete_verts`` starts lines of template vertex ranges ``a - b`` (inclusive) and single indices:
  template vertices the layer hides.

Sections: every numeric line after ``verts`` is a vertex line and every one after ``delete_verts`` a
hidden-vertex line; keyword and blank lines in between do not end a section. MPFB2 ends the
``verts`` section at any keyword but ``material``/``vertexboneweights_file``; the published files
need the wider rule (``shoes02`` writes ``material``, ``eyebrow010`` writes ``tag`` between
``verts 0`` and its first vertex line), and the vertex count is checked against the mesh's.

Offsets stay in the file's own axes and units (MakeHuman: y-up decimetres); the fitter converts.
Hand-written because no maintained Python package reads the format outside Blender (MPFB2 needs ``bpy``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import BindingFileError

__all__ = ["Binding", "AxisReference", "read_binding"]

_AXES = ("x_scale", "y_scale", "z_scale")
_IGNORED = {"max_pole", "vertexboneweights_file", "description"}


@dataclass(frozen=True)
class AxisReference:
    """One ``x_scale``/``y_scale``/``z_scale`` line: template vertices ``first``, ``second`` and the
    distance between them on this axis when the layer was made (file units)."""

    first: int
    second: int
    distance: float


@dataclass(eq=False)
class Binding:
    """One binding file as written.

    Attributes:
        path: the file read.
        basemesh: the template it binds to (``hm08`` for MakeHuman).
        name, uuid: as written ("" when absent).
        tags: ``tag`` values in file order.
        obj_file: the layer mesh, resolved beside the file (None when the file names none).
        material: the ``material`` path, resolved beside the file (None when absent).
        z_depth: draw order (MPFB2's default 50 when absent).
        scales: per axis (x, y, z of the file's frame) the reference, or None where absent.
        indices: [M, 3] int64 template vertices of each layer vertex.
        weights: [M, 3] float64 their weights.
        offsets: [M, 3] float64 offsets in the file's axes and units (before scaling).
        delete_vertices: sorted unique int64 template vertices the layer hides.
        license: the ``# license`` comment's text ("" when absent).
    """

    path: Path
    basemesh: str
    name: str
    uuid: str
    tags: tuple[str, ...]
    obj_file: Path | None
    material: Path | None
    z_depth: int
    scales: tuple[AxisReference | None, AxisReference | None, AxisReference | None]
    indices: np.ndarray
    weights: np.ndarray
    offsets: np.ndarray
    delete_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    license: str = ""

    @property
    def num_vertices(self) -> int:
        """M, the layer mesh's vertex count."""
        return int(self.indices.shape[0])

    @property
    def max_template_index(self) -> int:
        """The largest template vertex the binding refers to (weights, scales and hidden vertices)."""
        refs = [int(self.indices.max(initial=-1)), int(self.delete_vertices.max(initial=-1))]
        refs += [max(s.first, s.second) for s in self.scales if s is not None]
        return max(refs)


class _Reader:
    """State of one file's parse: where it is, so that every error names the file and the line."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.number = 0

    def fail(self, problem: str) -> BindingFileError:
        return BindingFileError(f"{self.path}, line {self.number}: {problem}; fix the line or use the "
                                f"published file (MPFB2 documents the format: docs/fileformats/mhclo.md)")

    def integer(self, word: str, what: str) -> int:
        try:
            value = int(word)
        except ValueError:
            raise self.fail(f"{what} {word!r} is not an integer") from None
        if value < 0:
            raise self.fail(f"{what} {value} is negative")
        return value

    def number_(self, word: str, what: str) -> float:
        try:
            value = float(word)
        except ValueError:
            raise self.fail(f"{what} {word!r} is not a number") from None
        if not np.isfinite(value):
            raise self.fail(f"{what} {word!r} is not finite")
        return value


def _vertex_rows(reader: _Reader, rows: list[tuple[int, list[str]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vertex lines as [M, 3] indices, weights and offsets: one numpy parse of the lines of 9 values
    (a suit has ~8,000), and line by line only to name a bad line or for the single-index form."""
    indices = np.zeros((len(rows), 3), dtype=np.int64)
    weights = np.zeros((len(rows), 3), dtype=np.float64)
    offsets = np.zeros((len(rows), 3), dtype=np.float64)
    full = [n for n, (_, words) in enumerate(rows) if len(words) == 9]
    try:
        values = np.array([rows[n][1] for n in full], dtype=np.float64).reshape(len(full), 9)
        whole = values[:, :3].astype(np.int64)
        if not (np.isfinite(values).all() and (whole == values[:, :3]).all() and (whole >= 0).all()):
            raise ValueError("not plain indices and finite numbers")
    except ValueError:
        whole = values = None
    if whole is not None:
        indices[full], weights[full], offsets[full] = whole, values[:, 3:6], values[:, 6:]
    for n, (number, words) in enumerate(rows):
        if whole is None or len(words) != 9:
            reader.number = number
            indices[n], weights[n], offsets[n] = _vertex_line(reader, words)
    return indices, weights, offsets


def _vertex_line(reader: _Reader, words: list[str]) -> tuple[list[int], list[float], list[float]]:
    if len(words) == 1:
        index = reader.integer(words[0], "vertex index")
        return [index, index, index], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    if len(words) != 9:
        raise reader.fail(f"a vertex line has {len(words)} values; it needs 9 (i j k wi wj wk dx dy dz) or 1 (i)")
    indices = [reader.integer(word, "vertex index") for word in words[:3]]
    values = [reader.number_(word, "weight" if n < 3 else "offset") for n, word in enumerate(words[3:])]
    return indices, values[:3], values[3:]


def _delete_line(reader: _Reader, words: list[str], into: list[np.ndarray]) -> None:
    position = 0
    while position < len(words):
        start = reader.integer(words[position], "hidden vertex")
        if position + 1 < len(words) and words[position + 1] == "-":
            if position + 2 >= len(words):
                raise reader.fail(f"the range '{start} -' has no end")
            end = reader.integer(words[position + 2], "hidden vertex")
            if end < start:
                raise reader.fail(f"the range {start} - {end} runs backwards")
            into.append(np.arange(start, end + 1, dtype=np.int64))
            position += 3
        else:
            into.append(np.array([start], dtype=np.int64))
            position += 1


def _is_data(words: list[str]) -> bool:
    return words[0].lstrip("-").replace(".", "", 1).isdigit()


#: parsed bindings of this process by (path as given, BLAKE2 digest of the file's bytes), oldest first
_PARSED: dict[tuple[str, bytes], Binding] = {}
#: at most this many kept (MakeHuman's catalogue has 60 binding files; a test session reads a few more)
_PARSED_LIMIT = 256


def read_binding(path: str | os.PathLike) -> Binding:
    """Read a ``.mhclo`` or ``.proxy`` file (see the module doc); ``BindingFileError`` names file and line.

    Checks beyond parsing: ``basemesh`` and a ``verts`` section are present, and the vertex lines
    are as many as written (the layer mesh's vertex count is checked against them by the caller,
    :func:`morph.layers.read_layer`).

    Parsed once per process and file content: listing a catalogue (``morph assets list``, the
    LOD and wear checks of every run write) reads all 60 of MakeHuman's files, ~3 s of parsing,
    where reading and hashing their bytes takes milliseconds. The key is the bytes' digest, not the
    modification time (trimesh keys its caches by content too): a file rewritten within the
    file system's timestamp granularity is still read anew. Each call returns its own copy.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BindingFileError(f"cannot read binding file {path}: {exc.strerror or exc}") from exc
    key = (str(path), hashlib.blake2b(data, digest_size=16).digest())
    binding = _PARSED.get(key)
    if binding is None:
        binding = _parse(path, data.decode("utf-8", errors="surrogateescape"))
        _PARSED[key] = binding
        while len(_PARSED) > _PARSED_LIMIT:
            del _PARSED[next(iter(_PARSED))]
    return dataclasses.replace(binding, indices=binding.indices.copy(), weights=binding.weights.copy(),
                               offsets=binding.offsets.copy(), delete_vertices=binding.delete_vertices.copy())


def _parse(path: Path, text: str) -> Binding:
    """The :class:`Binding` of ``text``, the contents of ``path`` (errors name ``path`` and the line)."""
    reader = _Reader(path)
    lines = text.splitlines()
    header: dict[str, str] = {}
    tags: list[str] = []
    scales: dict[str, AxisReference] = {}
    vertex_rows: list[tuple[int, list[str]]] = []
    hidden: list[np.ndarray] = []
    license_text, section, saw_verts = "", "", False
    for reader.number, raw in enumerate(lines, start=1):
        words = raw.split()
        if not words:
            continue
        if words[0].startswith("#"):
            if len(words) > 2 and words[1].lower().rstrip(":") == "license":
                license_text = " ".join(words[2:])
            continue
        if section == "verts" and _is_data(words):
            vertex_rows.append((reader.number, words))
            continue
        if section == "delete" and _is_data(words):
            _delete_line(reader, words, hidden)
            continue
        key = words[0]
        if key == "verts":
            section, saw_verts = "verts", True
        elif key == "delete_verts":
            section = "delete"
            _delete_line(reader, words[1:], hidden)
        elif key in _AXES:
            if len(words) != 4:
                raise reader.fail(f"{key} needs two vertex indices and a distance, got {' '.join(words[1:])!r}")
            distance = reader.number_(words[3], f"{key} distance")
            if distance <= 0:
                raise reader.fail(f"{key} distance {distance} must be positive")
            scales[key] = AxisReference(reader.integer(words[1], f"{key} vertex"),
                                        reader.integer(words[2], f"{key} vertex"), distance)
        elif key == "tag":
            tags.append(" ".join(words[1:]))
        elif key in ("basemesh", "name", "uuid", "obj_file", "material", "z_depth"):
            if len(words) < 2:
                raise reader.fail(f"{key} has no value")
            header[key] = " ".join(words[1:])
        elif key not in _IGNORED:
            raise reader.fail(f"unknown keyword {key!r}")
    reader.number = len(lines)
    if "basemesh" not in header:
        raise reader.fail("no 'basemesh' line (the template the layer binds to, e.g. 'basemesh hm08')")
    if not saw_verts or not vertex_rows:
        raise reader.fail("no 'verts 0' section with vertex lines")
    indices, weights, offsets = _vertex_rows(reader, vertex_rows)
    reader.number = len(lines)
    try:
        z_depth = int(header.get("z_depth", "50"))
    except ValueError:
        raise reader.fail(f"z_depth {header['z_depth']!r} is not an integer") from None
    return Binding(
        path=path, basemesh=header["basemesh"], name=header.get("name", ""), uuid=header.get("uuid", ""),
        tags=tuple(tags),
        obj_file=path.parent / header["obj_file"] if "obj_file" in header else None,
        material=path.parent / header["material"] if "material" in header else None,
        z_depth=z_depth, scales=tuple(scales.get(axis) for axis in _AXES),
        indices=indices, weights=weights, offsets=offsets,
        delete_vertices=np.unique(np.concatenate(hidden)) if hidden else np.zeros(0, np.int64),
        license=license_text)
