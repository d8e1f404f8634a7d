"""Fast paths for reading the ~150 ICT-FaceKit shape OBJs with numpy.

The neutral mesh is read once with ``morph.prior.read_obj`` (polygons as written, per-corner
UVs). The identity and expression files only contribute their ordered ``v`` lines, and there are
153 of them of 26,719 vertices each: a line-by-line reader takes ~130 ms a file, while the ``v``
lines of an ICT file are one contiguous block that a single regex finds and one numpy call
parses (~25 ms). Whether a shape's faces equal the neutral's is first checked by comparing the
raw bytes from the first ``f`` line on, and only parsed when those differ.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from morph.errors import InvalidMeshError

__all__ = ["read_vertices", "polygon_block"]

_VERTEX_LINE = re.compile(rb"^v[ \t]+(.*)$", re.M)
_VERTEX_BLOCK = re.compile(rb"(?:^v [^\n]*\n)+", re.M)


def read_vertices(data: bytes, path: Path) -> np.ndarray:
    """The ``v`` lines of an OBJ file's bytes -> [N, 3] float64, in file order.

    Fast path: the ``v`` lines form one contiguous block of ``v x y z`` lines (every ICT file);
    otherwise each ``v`` line is split on its own and extra components (w, colours) are dropped.
    """
    block = _VERTEX_BLOCK.search(data)
    total = data.count(b"\nv ") + data.startswith(b"v ")
    if block is not None and block.group().count(b"\n") == total:
        values = np.array(block.group().translate(None, b"v").split(), dtype=np.float64)
        if values.size == 3 * total:
            return values.reshape(total, 3)
    lines = _VERTEX_LINE.findall(data)
    if not lines:
        raise InvalidMeshError(f"{path} has no vertices (`v` lines); it is not an ICT-FaceKit OBJ")
    try:
        return np.array([line.split()[:3] for line in lines], dtype=np.float64)
    except ValueError as exc:
        raise InvalidMeshError(f"{path} has a malformed `v` line ({exc})") from exc


def polygon_block(data: bytes) -> bytes:
    """Everything from the first ``f`` line on: equal blocks mean equal faces."""
    if data.startswith(b"f "):
        return data
    start = data.find(b"\nf ")
    return data[start + 1:] if start >= 0 else b""
