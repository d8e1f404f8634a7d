"""Procedural meshes for tests, benchmarks and third-party conformance runs (no data files needed).

:func:`probe_mesh` is a closed, humanoid-like test subject in the prior's frame (z-up, metres,
facing −y): an ellipsoid body and a head with a nose that points to −y, each an icosphere, with
a per-triangle UV atlas on two UDIM tiles and vertex groups ``nose_tip`` and ``back_of_head``.
At the default subdivisions it has 25,600 triangles, the density the rendering notes measured.
"""

from __future__ import annotations

import math

import torch

from ..types import MeshTopology

__all__ = ["icosphere", "probe_mesh", "triangle_atlas"]


def icosphere(subdivisions: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Unit sphere: ([N, 3] float32 vertices, [20·4^s, 3] int64 counter-clockwise faces)."""
    t = (1 + math.sqrt(5)) / 2
    verts = torch.tensor([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                          [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                         dtype=torch.float64)
    faces = torch.tensor([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                          [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                          [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                          [8, 6, 7], [9, 8, 1]])
    verts = verts / verts.norm(dim=1, keepdim=True)
    for _ in range(subdivisions):
        edges = torch.cat([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        unique, inverse = torch.unique(edges.sort(dim=1).values, dim=0, return_inverse=True)
        middle = verts[unique].mean(dim=1)
        middle = middle / middle.norm(dim=1, keepdim=True)
        mid = (inverse + verts.shape[0]).reshape(3, -1).T  # midpoints of edges 01, 12, 20
        a, b, c = faces.unbind(1)
        ab, bc, ca = mid.unbind(1)
        faces = torch.cat([torch.stack(f, dim=1) for f in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))])
        verts = torch.cat([verts, middle])
    return verts.float(), faces


def triangle_atlas(num_triangles: int, tiles: int = 2, margin: float = 0.12) -> torch.Tensor:
    """[F, 3, 2] UVs giving each triangle its own cell of a grid, spread over ``tiles`` UDIM tiles in u."""
    per_tile = math.ceil(num_triangles / tiles)
    grid = math.ceil(math.sqrt(per_tile))
    index = torch.arange(num_triangles)
    tile, within = index // per_tile, index % per_tile
    cell = torch.stack([within % grid, within // grid], dim=1).double()
    corners = torch.tensor([[margin, margin], [1 - margin, margin], [margin, 1 - margin]], dtype=torch.float64)
    uvs = (cell[:, None, :] + corners) / grid
    uvs[..., 0] += tile[:, None].double()
    return uvs.float()


def probe_mesh(body_subdivisions: int = 5, head_subdivisions: int = 4) -> tuple[torch.Tensor, MeshTopology]:
    """A humanoid-like closed test mesh: ([N, 3] world vertices, its MeshTopology).

    The nose tip (vertex group ``nose_tip``) sticks 5 cm out of the face toward −y, so a front
    camera (morph azimuth 0) sees it and a back camera does not.
    """
    body, body_faces = icosphere(body_subdivisions)
    head, head_faces = icosphere(head_subdivisions)
    body = body * torch.tensor([0.22, 0.13, 0.55]) + torch.tensor([0.0, 0.0, 0.75])
    forward = torch.tensor([0.0, -1.0, 0.0])
    tip = int(torch.argmax(head @ forward))
    angle = torch.arccos((head @ head[tip]).clamp(-1, 1))
    head = head * (1 + 0.45 * torch.exp(-(angle / 0.22) ** 2))[:, None]
    back = int(torch.argmax(head @ -forward))
    head = head * 0.11 + torch.tensor([0.0, 0.0, 1.40])
    verts = torch.cat([body, head])
    faces = torch.cat([body_faces, head_faces + body.shape[0]])
    num_faces = faces.shape[0]
    uvs = triangle_atlas(num_faces).reshape(-1, 2)
    corner_uvs = torch.arange(3 * num_faces).reshape(num_faces, 3)
    topology = MeshTopology(
        triangles=faces, polygon_sizes=torch.full((num_faces,), 3), polygon_vertices=faces.reshape(-1),
        uvs=uvs, polygon_uvs=corner_uvs.reshape(-1), triangle_uvs=corner_uvs,
        triangle_polygon=torch.arange(num_faces), num_vertices=verts.shape[0],
        vertex_groups={"nose_tip": torch.tensor([tip + body.shape[0]]),
                       "back_of_head": torch.tensor([back + body.shape[0]])})
    return verts, topology
