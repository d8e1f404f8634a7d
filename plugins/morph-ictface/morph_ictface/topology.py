"""Polygons -> ``MeshTopology``, and cutting a model down to chosen submeshes.

Render triangles are morph's fan split of each source polygon
(``morph.prior.topology_from_polygons``: ``(c0, c1, c2), (c0, c2, c3)``), so they keep the
polygon's counter-clockwise winding; quads and triangles stay as published for export. A submesh
selection keeps the published polygon and vertex ranges of those submeshes and their render
triangles, renumbers vertices and UVs densely in model order, and drops the vertex groups it no
longer covers.
"""

from __future__ import annotations

import numpy as np
import torch

from morph.errors import ConfigError
from morph.prior import LinearModel, topology_from_polygons
from morph.types import MeshTopology

from .layout import SUBMESHES

__all__ = ["build_topology", "select_submeshes"]


def _long(array: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.ascontiguousarray(array), dtype=torch.int64)


def build_topology(uvs: np.ndarray, polygon_sizes: np.ndarray, polygon_vertices: np.ndarray,
                   polygon_uvs: np.ndarray, num_vertices: int, expression_names=(),
                   expression_deltas: torch.Tensor | None = None,
                   vertex_groups: dict[str, np.ndarray] | None = None) -> MeshTopology:
    """A ``MeshTopology`` from source polygons (0-based int arrays) and UVs [T, 2]."""
    return topology_from_polygons(
        _long(polygon_sizes), _long(polygon_vertices), torch.as_tensor(uvs, dtype=torch.float32),
        _long(polygon_uvs), int(num_vertices),
        vertex_groups={name: _long(index) for name, index in (vertex_groups or {}).items()},
        expression_names=tuple(expression_names), expression_deltas=expression_deltas)


def _ranges(names, start: str, stop: str, size: int) -> np.ndarray:
    keep = np.zeros(size, dtype=bool)
    for name in names:
        keep[getattr(SUBMESHES[name], start):getattr(SUBMESHES[name], stop)] = True
    return keep


def _check_self_contained(names, keep_vertex: np.ndarray, corner_vertices: np.ndarray) -> None:
    """The chosen polygons may only use chosen vertices (e.g. the sockets need ``face``)."""
    if keep_vertex[corner_vertices].all():
        return
    starts = np.array([sub.vertex_start for sub in SUBMESHES.values()])
    outside = np.unique(corner_vertices[~keep_vertex[corner_vertices]])
    needed = sorted({list(SUBMESHES)[i] for i in np.searchsorted(starts, outside, "right") - 1})
    raise ConfigError(f"geometry.submeshes={list(names)}: their polygons use vertices of "
                      f"{needed}; add those submeshes too")


def select_submeshes(model: LinearModel, names: tuple[str, ...]) -> LinearModel:
    """The full ICT model (all 17 submeshes) cut down to ``names`` (validated, model order)."""
    if names == tuple(SUBMESHES):
        return model
    topo = model.topology
    sizes = topo.polygon_sizes.numpy()
    keep_vertex = _ranges(names, "vertex_start", "vertex_stop", topo.num_vertices)
    keep_polygon = _ranges(names, "polygon_start", "polygon_stop", len(sizes))
    keep_corner = np.repeat(keep_polygon, sizes)
    corner_vertices = topo.polygon_vertices.numpy()[keep_corner]
    _check_self_contained(names, keep_vertex, corner_vertices)
    new_vertex = np.cumsum(keep_vertex) - 1
    new_polygon = np.cumsum(keep_polygon) - 1
    corner_uvs = topo.polygon_uvs.numpy()[keep_corner]
    used_uvs, new_uvs = np.unique(corner_uvs, return_inverse=True)
    new_uv = np.full(len(topo.uvs), -1, dtype=np.int64)
    new_uv[used_uvs] = np.arange(len(used_uvs))
    keep_triangle = keep_polygon[topo.triangle_polygon.numpy()]  # the same fan split, renumbered
    kept = np.nonzero(keep_vertex)[0]
    groups = {name: _long(new_vertex[index.numpy()]) for name, index in topo.vertex_groups.items()
              if keep_vertex[index.numpy()].all()}
    deltas = topo.expression_deltas
    topology = MeshTopology(
        triangles=_long(new_vertex[topo.triangles.numpy()[keep_triangle]]),
        polygon_sizes=_long(sizes[keep_polygon]), polygon_vertices=_long(new_vertex[corner_vertices]),
        uvs=topo.uvs[torch.as_tensor(used_uvs)], polygon_uvs=_long(new_uvs.reshape(-1)),
        triangle_uvs=_long(new_uv[topo.triangle_uvs.numpy()[keep_triangle]]),
        triangle_polygon=_long(new_polygon[topo.triangle_polygon.numpy()[keep_triangle]]),
        num_vertices=len(kept), expression_names=topo.expression_names,
        expression_deltas=None if deltas is None else _take_vertices(deltas, kept),
        vertex_groups=groups)
    return LinearModel(mean=_take_vertices(model.mean[None], kept)[0],
                       basis=_take_vertices(model.basis, kept), lower=model.lower,
                       upper=model.upper, topology=topology, metadata=dict(model.metadata))


def _take_vertices(per_vertex: torch.Tensor, kept: np.ndarray) -> torch.Tensor:
    """[M, N, 3] -> [M, len(kept), 3]; a contiguous range (the default prefix) is a plain slice."""
    if kept[-1] - kept[0] + 1 == len(kept):
        return per_vertex[:, int(kept[0]):int(kept[-1]) + 1].contiguous()
    return per_vertex.index_select(1, torch.as_tensor(kept)).contiguous()
