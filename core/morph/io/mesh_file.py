"""Meshes from other tools (OBJ, GLB, PLY, … through trimesh; USD through ``pxr``) as a morph
topology plus UDIM textures.

Baselines (DreamFusion, Magic3D, MVDream exports…) arrive as triangle meshes with a texture,
with vertex colours, with one material colour, or bare. Each becomes what a morph run folder
holds — world-frame vertices (z-up), a :class:`~morph.types.MeshTopology` and albedo textures
per UDIM tile — so that ``morph score`` renders them with exactly the same cameras, lights and
albedo sampling as morph's own outputs:

* every sub-mesh of the file (with its scene transform applied) gets its own UDIM tile
  (1001, 1002, …) holding its texture, its baked vertex/face colours (:mod:`.color_atlas`), or
  a flat colour (the material's, else grey);
* texture UVs are per corner and each triangle is shifted by whole tiles into [0, 1]² (glTF's
  default REPEAT wrapping), then into its sub-mesh's tile; a glTF base colour factor multiplies
  its texture, as the glTF specification says;
* axes: glTF files are y-up (front +z) by specification and OBJ files are y-up by convention
  (morph writes them so); ``up="z"`` reads a file already in morph's z-up frame. USD files
  (``.usd``, ``.usda``, ``.usdc``) declare their axis and units, and are read by them
  (:mod:`.usd`); each material subset (and ``<UDIM>`` tile) is a sub-mesh.

The one entry that reads any supported mesh file, chosen by its suffix; :mod:`morph.scoring` (``morph
score``, ``morph eval``) renders what it returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError, InvalidMeshError
from ..input_paths import path_problem
from ..types import MeshTopology
from .color_atlas import bake_corner_colors

__all__ = ["LoadedMesh", "load_mesh_file", "GREY_ALBEDO", "UP_AXES", "check_up"]

GREY_ALBEDO = 0.5
#: side of the flat texture written for a single-colour sub-mesh
_FLAT_SIZE = 4


@dataclass(frozen=True, eq=False)
class LoadedMesh:
    """A mesh file in morph's terms.

    Attributes:
        verts_world: [N, 3] float32, world frame (z-up, front −y), the file's units.
        topology: triangles only (polygon_sizes all 3), per-corner UVs on UDIM tiles.
        textures: UDIM tile -> [H, W, 3] uint8 albedo, row 0 = top (as ``RunRecord.textures``).
        albedo_sources: per sub-mesh, where its albedo came from
            ("texture", "vertex colours", "face colours", "material colour", "grey").
    """

    verts_world: torch.Tensor
    topology: MeshTopology
    textures: dict[int, np.ndarray] = field(default_factory=dict)
    albedo_sources: tuple[str, ...] = ()


def _tile(index: int) -> tuple[int, int, int]:
    """Sub-mesh index -> (UDIM tile, u offset, v offset)."""
    u, v = index % 10, index // 10
    return 1001 + u + 10 * v, u, v


def _texture_image(material) -> tuple[np.ndarray | None, np.ndarray]:
    """(texture as float [H, W, 3] or None, colour factor [3]) of a trimesh material."""
    image = getattr(material, "baseColorTexture", None)
    factor = getattr(material, "baseColorFactor", None)
    if image is None:
        image = getattr(material, "image", None)
        factor = None  # an OBJ map_Kd replaces Kd in DCC tools
    if factor is None:
        factor = np.ones(3)
    else:
        factor = np.asarray(factor, dtype=np.float64)[:3]
        factor = factor / 255.0 if factor.max() > 1.0 else factor
    pixels = None if image is None else np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    return pixels, factor


def _flat_color(mesh) -> tuple[np.ndarray | None, str]:
    material = getattr(mesh.visual, "material", None)
    if material is not None:
        color = getattr(material, "baseColorFactor", None)
        if color is None:
            color = getattr(material, "diffuse", None)
        if color is not None:
            color = np.asarray(color, dtype=np.float64)[:3]
            return (color / 255.0 if color.max() > 1.0 else color), "material colour"
    return None, "grey"


def _sub_mesh_albedo(mesh, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, str]:
    """(texture [H, W, 3] float, corner UVs [F, 3, 2] in [0, 1], source) of one trimesh.Trimesh."""
    visual = mesh.visual
    if visual.kind == "texture" and getattr(visual, "uv", None) is not None:
        pixels, factor = _texture_image(visual.material)
        if pixels is not None:
            corner_uvs = np.asarray(visual.uv, dtype=np.float64)[faces]
            corner_uvs = corner_uvs - np.floor(corner_uvs.mean(axis=1, keepdims=True))
            return pixels * factor, np.clip(corner_uvs, 0.0, 1.0), "texture"
    if visual.kind in ("vertex", "face"):
        if visual.kind == "vertex":
            corner = np.asarray(visual.vertex_colors, dtype=np.float64)[faces, :3] / 255.0
        else:
            corner = np.repeat(np.asarray(visual.face_colors, dtype=np.float64)[:, None, :3] / 255.0, 3, axis=1)
        atlas, corner_uvs = bake_corner_colors(corner)
        return atlas / 255.0, corner_uvs.astype(np.float64), f"{visual.kind} colours"
    color, source = _flat_color(mesh) if visual.kind == "texture" else (None, "grey")
    color = np.full(3, GREY_ALBEDO) if color is None else color
    flat = np.broadcast_to(color, (_FLAT_SIZE, _FLAT_SIZE, 3)).copy()
    return flat, np.full((len(faces), 3, 2), 0.5), source


#: the up axes a mesh file may be read with (``--up`` of ``morph score`` and ``morph eval``): axis -> files that use it
UP_AXES = {"y": "glTF, most OBJ", "z": "morph's world frame"}


def check_up(up: str) -> str:
    """``ConfigError`` unless ``up`` is a key of :data:`UP_AXES`; checked before anything is read or run."""
    if up not in UP_AXES:
        allowed = ", ".join(f"{axis} ({files})" for axis, files in UP_AXES.items())
        raise ConfigError(f"--up {up!r} is not an up axis; pass one of {allowed} (USD files declare their own)")
    return up


def _to_world(points: np.ndarray, up: str) -> np.ndarray:
    if up == "z":
        return points
    # y-up, front +z (glTF) -> morph z-up, front −y: morph (x, y, z) = file (x, −z, y)
    return np.stack([points[:, 0], -points[:, 2], points[:, 1]], axis=1)


def _trimesh_pieces(path: Path, up: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]]:
    """(verts_world [n, 3], faces [f, 3], texture [H, W, 3] float, corner uvs [f, 3, 2] in [0, 1], source)."""
    import trimesh

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable or unknown formats
        raise InvalidMeshError(f"cannot read {path} as a mesh ({type(exc).__name__}: {exc}); "
                               f"use OBJ, GLB/glTF, USD, PLY, STL or OFF") from exc
    pieces = []
    for mesh in (m for m in scene.dump() if isinstance(m, trimesh.Trimesh) and len(m.faces) > 0):
        faces = np.asarray(mesh.faces, dtype=np.int64)
        texture, uvs, source = _sub_mesh_albedo(mesh, faces)
        pieces.append((_to_world(np.asarray(mesh.vertices, dtype=np.float64), up), faces, texture, uvs, source))
    return pieces


def _usd_texture(path: str, tile: int | None) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    name = path.replace("<UDIM>", str(tile)) if tile is not None else path
    try:
        with Image.open(name) as image:
            return np.asarray(image.convert("RGB"), dtype=np.float64) / 255.0
    except (OSError, UnidentifiedImageError) as exc:
        raise InvalidMeshError(f"cannot read texture {name} of a USD material: {exc}") from exc


def _usd_pieces(path: Path) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, str]]:
    """As :func:`_trimesh_pieces`, from :mod:`.usd` (one piece per material subset and texture tile)."""
    from .usd import read_usd_parts

    pieces = []
    for part in read_usd_parts(path):
        used, faces = np.unique(part.faces, return_inverse=True)  # only this piece's vertices
        part.verts, part.faces = part.verts[used], faces.reshape(-1, 3)
        if part.texture is None:
            color = np.full(3, GREY_ALBEDO) if part.color is None else np.clip(part.color, 0.0, 1.0)
            flat = np.broadcast_to(color, (_FLAT_SIZE, _FLAT_SIZE, 3)).copy()
            pieces.append((part.verts, part.faces, flat, np.full((len(part.faces), 3, 2), 0.5), part.source))
            continue
        shift = np.floor(part.corner_uvs.mean(axis=1))  # [f, 2] whole tiles of each triangle
        udim = "<UDIM>" in part.texture
        tiles = (1001 + shift[:, 0] + 10 * shift[:, 1]).astype(np.int64) if udim else np.zeros(len(part.faces), int)
        for tile in np.unique(tiles):
            chosen = tiles == tile
            uvs = np.clip(part.corner_uvs[chosen] - shift[chosen][:, None], 0.0, 1.0)
            texture = _usd_texture(part.texture, int(tile) if udim else None)
            pieces.append((part.verts, part.faces[chosen], texture, uvs, "texture"))
    return pieces


def load_mesh_file(path: str | Path, up: str = "y") -> LoadedMesh:
    """Load a mesh file written by any tool; raise ``InvalidMeshError`` naming the file when unusable.

    ``up`` is the axis of OBJ/glTF/… files; USD files declare theirs (``upAxis``) and are read by it.
    """
    from .usd import USD_SUFFIXES

    path = Path(path)
    check_up(up)
    problem = path_problem(path)
    if problem:
        raise InvalidMeshError(f"mesh file {path} {problem}; pass a mesh file (.obj, .glb, .ply, .usd …)")
    pieces = _usd_pieces(path) if path.suffix.lower() in USD_SUFFIXES else _trimesh_pieces(path, up)
    if not pieces:
        raise InvalidMeshError(f"{path} holds no triangles (point clouds and empty scenes cannot be scored)")
    verts, triangles, corner_uvs, textures, sources = [], [], [], {}, []
    offset = 0
    for index, (piece_verts, faces, texture, uvs, source) in enumerate(pieces):
        tile, u_offset, v_offset = _tile(index)
        textures[tile] = np.rint(np.clip(texture, 0.0, 1.0) * 255).astype(np.uint8)
        # keep UVs strictly inside the tile so that floor() gives this tile, not its neighbour
        uvs = np.clip(uvs, 0.0, 1.0 - 1e-6) + np.array([u_offset, v_offset])
        verts.append(piece_verts)
        triangles.append(faces + offset)
        corner_uvs.append(uvs.reshape(-1, 2))
        sources.append(source)
        offset += len(piece_verts)
    verts_world = torch.tensor(np.concatenate(verts), dtype=torch.float32)
    if not torch.isfinite(verts_world).all():
        raise InvalidMeshError(f"{path} has non-finite vertex positions")
    tris = torch.tensor(np.concatenate(triangles), dtype=torch.int64)
    count = len(tris)
    corners = torch.arange(3 * count, dtype=torch.int64)
    topology = MeshTopology(
        triangles=tris, polygon_sizes=torch.full((count,), 3, dtype=torch.int64), polygon_vertices=tris.reshape(-1),
        uvs=torch.tensor(np.concatenate(corner_uvs), dtype=torch.float32), polygon_uvs=corners,
        triangle_uvs=corners.reshape(count, 3), triangle_polygon=torch.arange(count, dtype=torch.int64),
        num_vertices=int(verts_world.shape[0]))
    return LoadedMesh(verts_world, topology, textures, tuple(sources))
