"""Convert the ICT-FaceKit ``FaceXModel/`` OBJ files into one linear model (all 17 submeshes).

    mean      = W(neutral)                      [N, 3]    N = 26,719
    basis[k]  = W(identity{k:03d} − neutral)    [K, N, 3] σ-scaled modes: coefficient 1 = 1σ
    deltas[e] = W(expression_e − neutral)       [E, N, 3] ICT's expression shapes, ICT's names:
                                                the 53 of vertex_indices.json, then the published
                                                ones it does not list (cheekRaiser_L/R, PupilDilate_L/R)
    W         = the ICT -> world map of ``layout`` (rotation, cm -> m)

Differences are taken in float64 before the float32 cast, so identity k at coefficient 1
reproduces ``identity{k}.obj`` to float32 rounding. Every shape must have the neutral's vertex
count and faces, else ``TopologyMismatchError`` names the file. The sha256 of every byte read
becomes the model's ``source_sha256`` (part of the prior's ``version``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch

from morph.errors import InvalidMeshError, PriorFileError, TopologyMismatchError
from morph.prior import LinearModel, ObjMesh, read_obj, read_obj_vertices

from . import layout
from .source import REPOSITORY_URL, download_hint, expression_shapes, read_vertex_indices, source_files
from .topology import build_topology

__all__ = ["BOUND", "convert_facekit"]

BOUND = 6.0  # thesis: a = −6, b = 6 (±6σ)


def polygon_block(data: bytes) -> bytes:
    """Everything from the first ``f`` line on: equal blocks mean equal faces (checked before parsing)."""
    if data.startswith(b"f "):
        return data
    start = data.find(b"\nf ")
    return data[start + 1:] if start >= 0 else b""


def _read_obj(path: Path) -> ObjMesh:
    try:
        return read_obj(path)
    except InvalidMeshError as exc:
        raise InvalidMeshError(f"{exc}. {download_hint()}") from exc


def _read_neutral(path: Path) -> ObjMesh:
    neutral = _read_obj(path)
    if neutral.num_vertices != layout.NUM_VERTICES or neutral.num_polygons != layout.NUM_POLYGONS:
        raise TopologyMismatchError(
            f"{path} has {neutral.num_vertices} vertices and {neutral.num_polygons} polygons; ICT "
            f"Face Model Light has {layout.NUM_VERTICES} and {layout.NUM_POLYGONS}. Use the "
            f"FaceXModel folder as published. {download_hint()}")
    if neutral.polygon_uvs is None:
        raise InvalidMeshError(f"{path} has no texture coordinates (`f v/vt`); the UDIM layout "
                               f"comes from it, so use the file as published. {download_hint()}")
    return neutral


def _read_shape(path: Path, data: bytes, neutral: ObjMesh, neutral_polygons: bytes) -> np.ndarray:
    """[N, 3] float64 vertices of one identity/expression OBJ, checked against the neutral."""
    try:
        vertices = read_obj_vertices(path, data)  # one numpy parse of the contiguous `v` block
    except InvalidMeshError as exc:
        raise InvalidMeshError(f"{exc}. {download_hint()}") from exc
    fix = f"replace it with the published file. {download_hint()}"
    if vertices.shape != neutral.vertices.shape:
        raise TopologyMismatchError(f"{path} has {len(vertices)} vertices but the neutral mesh "
                                    f"has {neutral.num_vertices}; {fix}")
    if polygon_block(data) != neutral_polygons:  # same bytes is the common case; else compare
        shape = _read_obj(path)
        if not (np.array_equal(shape.polygon_sizes, neutral.polygon_sizes)
                and np.array_equal(shape.polygon_vertices, neutral.polygon_vertices)):
            raise TopologyMismatchError(f"{path}: its faces differ from the neutral mesh's "
                                        f"({shape.num_polygons} vs {neutral.num_polygons} "
                                        f"polygons, or other vertex indices); {fix}")
    return vertices


def _vertex_groups(indices: dict, path: Path) -> dict[str, np.ndarray]:
    groups = {name: np.arange(sub.vertex_start, sub.vertex_stop)
              for name, sub in layout.SUBMESHES.items()}
    groups["nose_tip"] = np.array([layout.NOSE_TIP])
    landmarks = np.asarray(indices.get("idx_to_landmark_verts", []), dtype=np.int64)
    if landmarks.size:
        if landmarks.min() < 0 or landmarks.max() >= layout.NUM_VERTICES:
            raise PriorFileError(f"{path}: 'idx_to_landmark_verts' refers to vertices outside "
                                 f"0..{layout.NUM_VERTICES - 1}. {download_hint()}")
        groups["landmarks"] = landmarks  # the 68 Multi-PIE points, in their order
    return groups


def convert_facekit(folder: Path, num_identities: int = 100, progress: bool | None = None) -> LinearModel:
    """Read ``folder`` (a FaceXModel folder) into a ``LinearModel`` of the full mesh.

    ``progress``: show a tqdm bar (None: only on a terminal).
    """
    from tqdm.auto import tqdm

    indices = read_vertex_indices(folder)
    expression_names = expression_shapes(folder, indices)
    files = source_files(folder, num_identities, expression_names)
    neutral_path, indices_path, shape_paths = files[0], files[1], files[2:]
    neutral_data = neutral_path.read_bytes()
    digest = hashlib.sha256(neutral_data)
    digest.update(indices_path.read_bytes())
    neutral = _read_neutral(neutral_path)
    neutral_polygons = polygon_block(neutral_data)
    basis = np.empty((num_identities, layout.NUM_VERTICES, 3), dtype=np.float32)
    deltas = np.empty((len(expression_names), layout.NUM_VERTICES, 3), dtype=np.float32)
    rows = [(basis, k) for k in range(num_identities)] + [(deltas, e) for e in range(len(deltas))]
    bar = tqdm(shape_paths, desc="ictface: converting FaceXModel", unit="file", leave=False,
               disable=None if progress is None else not progress)
    for (target, row), path in zip(rows, bar):
        data = path.read_bytes()
        digest.update(data)
        vertices = _read_shape(path, data, neutral, neutral_polygons)
        target[row] = layout.ict_to_world(vertices - neutral.vertices)
    bar.close()
    topology = build_topology(neutral.uvs, neutral.polygon_sizes, neutral.polygon_vertices,
                              neutral.polygon_uvs, layout.NUM_VERTICES, expression_names,
                              torch.from_numpy(deltas) if len(deltas) else None,
                              _vertex_groups(indices, indices_path))
    bound = torch.full((num_identities,), BOUND)
    metadata = {
        "name": "ictface", "source": "ICT-FaceKit FaceXModel (ICT Face Model Light)",
        "source_url": REPOSITORY_URL, "license": "MIT",
        "copyright": "Copyright (c) 2020 USC Institute for Creative Technologies",
        "source_sha256": digest.hexdigest(), "num_identities": num_identities,
        "basis_units": "metres per standard deviation, world frame",
        "frame": "world = 0.01 * (x, -z, y)_ict: z-up, metres, face toward -y",
    }
    return LinearModel(mean=torch.from_numpy(layout.ict_to_world(neutral.vertices).astype(np.float32)),
                       basis=torch.from_numpy(basis), lower=-bound, upper=bound,
                       topology=topology, metadata=metadata)
