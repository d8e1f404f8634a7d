"""Wavefront OBJ + MTL, read and written: polygons, per-corner UVs, groups and materials as in the file.

Why not trimesh: ``trimesh.load`` triangulates quads, merges vertices along UV seams and
re-indexes them, so the per-corner UV indices and the quads that an artist template exports
are lost, and two files of the same topology may come back with different vertex orders.
Prior templates (``morph.prior``) and the check that morph's own ``mesh.obj`` kept the prior's
polygons (:func:`morph.export.write_obj`) both need the file's own vertex order, its polygons as
written (quads stay quads), its ``vt`` list and the UV index of every polygon corner; this reader
keeps exactly those.

Supported: ``v`` (positions, extra colour columns ignored), ``vt``, ``f`` with ``v``,
``v/vt``, ``v/vt/vn`` and ``v//vn`` corners, negative (relative) indices, ``g``/``o`` names
(each becomes a vertex group), ``usemtl`` (each polygon's material) and ``mtllib`` (each
material's ``map_Kd``). Other statements (``vn``, ``s``, ``l``) are skipped. Polygons of more
than four corners are fan-split into triangles (MeshTopology keeps triangles and quads only)
and counted in ``ObjMesh.ngons_split``.

Axes: positions come back in the file's axes. OBJ declares no up axis; morph writes it y-up
(:mod:`morph.export.obj`), so :meth:`ObjMesh.world_vertices` turns such a file back into morph's
z-up world.

Writing (:func:`write_obj_mesh`, :func:`write_mtl`) is the reader's inverse: an :class:`ObjMesh`
(positions already in the file's axes) becomes ``v``/``vt``/``f`` lines with ``usemtl`` switched
wherever the polygon's material changes (polygons are never regrouped, which would reorder them),
and a material table becomes an MTL file. What goes into the mesh (which shape, which axes, one
material per UDIM tile, which textures) is the exporter's business (:mod:`morph.export.obj`).

:func:`read_obj_vertices` reads only the ``v`` lines, for the many shapes of one template: when
they form one contiguous block (files written by one tool: ICT FaceKit's 150 shapes of 26,719
vertices) one regex finds it and one numpy call parses it (~25 ms a file instead of ~130 ms).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from typing import Mapping, Sequence

from ..atomic import write_text
from ..errors import InvalidMeshError

__all__ = ["ObjMesh", "read_obj", "read_obj_vertices", "write_obj_mesh", "write_mtl"]


@dataclass(eq=False)
class ObjMesh:
    """One OBJ file as written.

    Attributes:
        vertices: [N, 3] float64, positions in the file's units and axes.
        polygon_sizes: [P] int64, 3 or 4.
        polygon_vertices: [C] int64, vertex index of each corner (C = polygon_sizes.sum()).
        uvs: [T, 2] float64 (``vt``), empty when the file has none.
        polygon_uvs: [C] int64 UV index of each corner, or None when the file has no ``vt``.
        groups: group/object name -> sorted unique vertex indices of its polygons.
        ngons_split: number of polygons with more than four corners that were fan-split.
        polygon_materials: [P] the ``usemtl`` name in force for each polygon ("" before any).
        material_textures: material name -> its ``map_Kd`` path, from the ``mtllib`` files.
        polygon_objects: [P] the ``g``/``o`` name in force for each polygon ("" before any), or
            empty; written as an ``o``/``g`` pair wherever it changes (one object per mesh part).
    """

    vertices: np.ndarray
    polygon_sizes: np.ndarray
    polygon_vertices: np.ndarray
    uvs: np.ndarray
    polygon_uvs: np.ndarray | None
    groups: dict[str, np.ndarray] = field(default_factory=dict)
    ngons_split: int = 0
    polygon_materials: list[str] = field(default_factory=list)
    material_textures: dict[str, str] = field(default_factory=dict)
    polygon_objects: list[str] = field(default_factory=list)

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def num_polygons(self) -> int:
        return int(self.polygon_sizes.shape[0])

    def world_vertices(self, up_axis: str = "y") -> np.ndarray:
        """[N, 3] float64 in morph's world (z-up, front −y) for a file written ``up_axis``-up.

        ``"y"``: the OBJ convention and what ``write_obj`` writes by default (file (x, y, z) =
        world (x, z, −y)); ``"z"``: the file is in morph's world already.
        """
        if up_axis == "z":
            return self.vertices
        if up_axis != "y":
            raise InvalidMeshError(f"up_axis must be 'y' (OBJ convention) or 'z' (morph world), got {up_axis!r}")
        from ..frames import MORPH_TO_Y_UP

        return self.vertices @ MORPH_TO_Y_UP


def _read_mtl(path: Path) -> dict[str, str]:
    """material name -> ``map_Kd`` of one MTL file ({} when it is missing)."""
    textures, current = {}, None
    if not path.is_file():
        return textures
    for raw in path.read_text(encoding="utf-8", errors="replace").splitlines():
        parts = raw.strip().split(maxsplit=1)
        if len(parts) == 2 and parts[0] == "newmtl":
            current = parts[1]
        elif len(parts) == 2 and parts[0] == "map_Kd" and current is not None:
            textures[current] = parts[1]
    return textures


def _read_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        raise InvalidMeshError(f"cannot read OBJ file {path}: {exc}") from exc


def _parse_vertices(path: Path, lines: list[str]) -> np.ndarray:
    rows = [line.split()[1:4] for line in lines if line.startswith("v ")]
    if not rows:
        raise InvalidMeshError(f"{path} has no vertices ('v' lines); is it an OBJ file?")
    try:
        vertices = np.asarray(rows, dtype=np.float64)
    except ValueError as exc:
        raise InvalidMeshError(f"{path} has a malformed 'v' line ({exc}); each needs x y z") from exc
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise InvalidMeshError(f"{path} has a malformed 'v' line (fewer than 3 coordinates); each needs x y z")
    if not np.isfinite(vertices).all():
        bad = int(np.flatnonzero(~np.isfinite(vertices).all(axis=1))[0])
        raise InvalidMeshError(f"{path} has non-finite vertex coordinates (first at vertex {bad + 1}: "
                               f"{vertices[bad].tolist()}); fix or re-export the mesh")
    return vertices


def _resolve(index: str, count: int, path: Path, what: str) -> int:
    value = int(index)
    resolved = value - 1 if value > 0 else count + value
    if not 0 <= resolved < count:
        raise InvalidMeshError(f"{path}: face refers to {what} {value}, but the file has {count}")
    return resolved


_VERTEX_BLOCK = re.compile(rb"(?:^v [^\n]*\n)+", re.M)


def read_obj_vertices(path: str | Path, data: bytes | None = None) -> np.ndarray:
    """Only the ``v`` positions of an OBJ: [N, 3] float64 in file order (see the module doc).

    ``data``: the file's bytes when the caller has read them already (they are not read again).
    """
    path = Path(path)
    if data is None:
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise InvalidMeshError(f"cannot read OBJ file {path}: {exc}") from exc
    block = _VERTEX_BLOCK.search(data)
    total = data.count(b"\nv ") + data.startswith(b"v ")
    if block is not None and block.group().count(b"\n") == total:
        try:
            values = np.array(block.group().translate(None, b"v").split(), dtype=np.float64)
        except ValueError:
            values = np.empty(0)
        if values.size == 3 * total and np.isfinite(values).all():
            return values.reshape(total, 3)
    return _parse_vertices(path, data.decode("utf-8", errors="replace").splitlines())


def read_obj(path: str | Path) -> ObjMesh:
    """Read an OBJ keeping its polygons, per-corner UVs and groups (see the module doc)."""
    path = Path(path)
    lines = _read_lines(path)
    vertices = _parse_vertices(path, lines)
    uv_rows = [line.split()[1:3] for line in lines if line.startswith("vt ")]
    uvs = np.asarray(uv_rows, dtype=np.float64).reshape(-1, 2)
    num_vertices, num_uvs = len(vertices), len(uvs)
    sizes: list[int] = []
    corner_vertices: list[int] = []
    corner_uvs: list[int] = []
    corners_with_uv = 0
    group_polygons: dict[str, list[int]] = {}
    current_groups: list[str] = []
    ngons = 0
    material, materials, material_textures = "", [], {}
    objects: list[str] = []
    for line in lines:
        if line.startswith(("g ", "o ")):
            current_groups = line.split()[1:2]
            continue
        if line.split(maxsplit=1)[:1] == ["usemtl"]:
            material = line.split(maxsplit=1)[1].strip() if len(line.split()) > 1 else ""
            continue
        if line.startswith("mtllib ") and len(line.split()) > 1:
            material_textures.update(_read_mtl(path.parent / line.split(maxsplit=1)[1].strip()))
            continue
        if not line.startswith("f "):
            continue
        fields = line.split()[1:]
        if len(fields) < 3:
            raise InvalidMeshError(f"{path}: face {line!r} has fewer than 3 corners")
        face_vertices, face_uvs = [], []
        for corner in fields:
            parts = corner.split("/")
            face_vertices.append(_resolve(parts[0], num_vertices, path, "vertex"))
            if len(parts) > 1 and parts[1]:
                face_uvs.append(_resolve(parts[1], num_uvs, path, "UV"))
                corners_with_uv += 1
            else:
                face_uvs.append(-1)
        fans = ([list(range(len(fields)))] if len(fields) <= 4
                else [[0, i, i + 1] for i in range(1, len(fields) - 1)])
        ngons += len(fields) > 4
        for fan in fans:
            for name in current_groups:
                group_polygons.setdefault(name, []).append(len(sizes))
            sizes.append(len(fan))
            materials.append(material)
            objects.append(current_groups[0] if current_groups else "")
            corner_vertices.extend(face_vertices[i] for i in fan)
            corner_uvs.extend(face_uvs[i] for i in fan)
    if not sizes:
        raise InvalidMeshError(f"{path} has no faces ('f' lines); a prior template needs polygons")
    if 0 < corners_with_uv < sum(len(line.split()) - 1 for line in lines if line.startswith("f ")):
        raise InvalidMeshError(f"{path}: some face corners have UV indices and some do not; "
                               f"re-export the mesh with UVs on every face")
    polygon_sizes = np.asarray(sizes, dtype=np.int64)
    polygon_vertices = np.asarray(corner_vertices, dtype=np.int64)
    corner_polygon = np.repeat(np.arange(len(sizes)), polygon_sizes)
    groups = {name: np.unique(polygon_vertices[np.isin(corner_polygon, polygons)])
              for name, polygons in group_polygons.items()}
    return ObjMesh(vertices=vertices, polygon_sizes=polygon_sizes, polygon_vertices=polygon_vertices,
                   uvs=uvs, polygon_uvs=np.asarray(corner_uvs, dtype=np.int64) if corners_with_uv else None,
                   groups=groups, ngons_split=ngons, polygon_materials=materials, polygon_objects=objects,
                   material_textures=material_textures)


#: the statements of every material :func:`write_mtl` writes before its maps: no ambient or specular
#: term, white diffuse (the albedo is baked into ``map_Kd``), opaque, colour-only illumination model
_UNLIT_MATERIAL = ("Ka 0 0 0", "Kd 1 1 1", "Ks 0 0 0", "Ns 10", "d 1", "illum 1")


def write_mtl(path: str | Path, materials: Mapping[str, Mapping[str, str]], comments: Sequence[str] = ()) -> Path:
    """Write an MTL file atomically: per material (in the mapping's order) ``newmtl``, the unlit statements
    and its maps (``{"map_Kd": "textures/albedo.1001.png", "map_Pr": …}``, in order); ``comments`` first."""
    lines = [f"# {comment}" for comment in comments]
    for name, maps in materials.items():
        lines += ["", f"newmtl {name}", *_UNLIT_MATERIAL]
        lines += [f"{statement} {value}" for statement, value in maps.items()]
    path = Path(path)
    write_text(path, "\n".join(lines) + "\n")
    return path


def _face_lines(mesh: ObjMesh) -> list[str]:
    """``o``/``g``, ``usemtl`` and ``f`` lines, 1-based, ``v/vt`` corners when the mesh has per-corner UVs."""
    offsets = np.concatenate([[0], np.cumsum(mesh.polygon_sizes)])
    corner_v = mesh.polygon_vertices + 1
    corner_uv = None if mesh.polygon_uvs is None else mesh.polygon_uvs + 1
    lines, current, current_object = [], None, None
    for index in range(mesh.num_polygons):
        name = mesh.polygon_objects[index] if mesh.polygon_objects else ""
        if name and name != current_object:
            lines += [f"o {name}", f"g {name}"]
            current_object, current = name, None  # each object states its material again
        material = mesh.polygon_materials[index] if mesh.polygon_materials else ""
        if material and material != current:
            lines.append(f"usemtl {material}")
            current = material
        start, end = offsets[index], offsets[index + 1]
        corners = (map(str, corner_v[start:end]) if corner_uv is None else
                   (f"{v}/{t}" for v, t in zip(corner_v[start:end], corner_uv[start:end])))
        lines.append("f " + " ".join(corners))
    return lines


def write_obj_mesh(path: str | Path, mesh: ObjMesh, comments: Sequence[str] = (), mtllib: str | None = None,
                   object_name: str | None = None, smooth: bool = True) -> Path:
    """Write ``mesh`` as an OBJ file atomically, the inverse of :func:`read_obj`.

    Args:
        mesh: positions in the file's axes and units; ``polygon_materials`` (one name per polygon,
            or empty) become ``usemtl`` lines, ``polygon_objects`` ``o``/``g`` lines; ``groups`` and ``material_textures`` are not written
            (the MTL file is :func:`write_mtl`'s).
        comments: ``#`` lines at the top of the file.
        mtllib: the MTL file's name relative to the OBJ (a ``mtllib`` line), or None.
        object_name: an ``o`` line, or None.
        smooth: ``s 1`` (one smoothing group: importers interpolate normals across polygons).
    """
    lines = [f"# {comment}" for comment in comments]
    lines += [f"mtllib {mtllib}"] if mtllib else []
    lines += [f"o {object_name}"] if object_name else []
    # %.9g round-trips float32 exactly, so vt (and float32 vertices) read back bit-identical.
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in mesh.vertices]
    lines += [f"vt {u:.9g} {v:.9g}" for u, v in mesh.uvs]
    lines += ["s 1"] if smooth else []
    lines += _face_lines(mesh)
    path = Path(path)
    write_text(path, "\n".join(lines) + "\n")
    return path
