"""A parametric capsule prior: the template for writing a third-party geometric prior.

The mesh is a UV sphere of quads (triangle fans at the poles) stretched into a capsule standing
on the xy plane (z-up, metres). Three linear components: length, radius and a belly bulge on
the front (−y) side, so the prior has a recognisable front for orientation tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from morph.prior import LinearModel, LinearPrior, topology_from_polygons

__all__ = ["CapsulePrior", "capsule_model"]


def _sphere(rings: int, segments: int):
    """Unit sphere: vertices [N,3], polygons (quads, pole triangles) CCW seen from outside, uvs."""
    verts = [(0.0, 0.0, 1.0)]
    for i in range(1, rings):
        theta = math.pi * i / rings
        for j in range(segments):
            phi = 2 * math.pi * j / segments
            verts.append((math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)))
    verts.append((0.0, 0.0, -1.0))
    south = len(verts) - 1

    def ring(i, j):
        return 1 + (i - 1) * segments + (j % segments)

    polygons = [[0, ring(1, j), ring(1, j + 1)] for j in range(segments)]
    for i in range(1, rings - 1):
        for j in range(segments):
            polygons.append([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1), ring(i, j + 1)])
    polygons += [[ring(rings - 1, j), south, ring(rings - 1, j + 1)] for j in range(segments)]
    return torch.tensor(verts, dtype=torch.float32), polygons


def capsule_model(rings: int = 12, segments: int = 16) -> LinearModel:
    unit, polygons = _sphere(rings, segments)
    height = 1.7
    mean = unit * torch.tensor([0.25, 0.25, height / 2]) + torch.tensor([0.0, 0.0, height / 2])
    length = torch.zeros_like(mean)
    length[:, 2] = (unit[:, 2] + 1) * 0.1
    radius = unit * torch.tensor([0.05, 0.05, 0.0])
    belly = torch.zeros_like(mean)
    belly[:, 1] = -0.05 * torch.clamp(-unit[:, 1], min=0) * (1 - unit[:, 2] ** 2)
    sizes = torch.tensor([len(p) for p in polygons])
    corners = torch.tensor([v for p in polygons for v in p])
    # Spherical UVs per vertex, one tile; per-corner indices equal vertex indices (no seams kept).
    uvs = torch.stack([(torch.atan2(unit[:, 1], unit[:, 0]) / (2 * math.pi)) % 1.0 * 0.98 + 0.01,
                       (unit[:, 2] + 1) / 2 * 0.98 + 0.01], dim=1)
    front = int(torch.argmin(mean[:, 1] - 0.01 * (mean[:, 2] - height / 2).abs()))
    # The public helper triangulates the polygons for rendering and checks every index.
    topology = topology_from_polygons(polygon_sizes=sizes, polygon_vertices=corners, uvs=uvs,
                                      polygon_uvs=corners.clone(), num_vertices=mean.shape[0],
                                      vertex_groups={"front": torch.tensor([front])})
    return LinearModel(mean=mean, basis=torch.stack([length, radius, belly]),
                       lower=torch.tensor([-1.0, -1.0, -1.0]), upper=torch.tensor([1.0, 1.0, 1.0]),
                       topology=topology, metadata={"name": "example", "source": "procedural capsule"})


class CapsulePrior(LinearPrior):
    """A capsule standing on the ground: length, radius and belly bulge."""

    name = "example"
    api_version = 1
    description = "Example third-party prior: a quad-meshed capsule with 3 shape coefficients."
    prompt_template = "{prompt}"

    @dataclass
    class Config:
        rings: int = 12  # rings of the capsule mesh (latitude)
        segments: int = 16  # segments of the capsule mesh (longitude)

    def load_model(self, config):
        return capsule_model(config.rings, config.segments), f"capsule-{config.rings}x{config.segments}"
