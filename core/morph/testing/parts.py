"""A tiny mesh made of two parts, for tests of everything that writes or shows parts separately.

``two_part_topology()`` is :mod:`morph.testing.tiny_prior`'s house (9 vertices, UDIM tiles 1001
and 1002) plus a second part, a ``"shell"`` a little outside it: the house's four walls and roof
(no floor, like a garment open at the bottom) on 9 vertices of its own, each the house vertex
of the same index pushed out by :data:`SHELL_SCALE` about the floor's centre, UVs in tile 1003.
Each shell vertex copies the skin weights and expression deltas of that house vertex (its
nearest), as a layer fitted to a body takes its weights from the body vertices it is bound to.
``tile_names`` = ``{1001: "body", 1002: "body", 1003: "shell"}``: the house is the two-tile part
``body``, the shell the one-tile part ``shell``.

``make_two_part_linear_model()`` is the tiny prior's model with the shell carried through its
shape space (each shell vertex moves with its house vertex, scaled), the joints unchanged;
``TinyPartsPrior`` is it as the geometry plugin ``tiny_parts`` (register it with
``registered_tiny_prior(TinyPartsPrior)``, write a run with ``write_tiny_run(folder,
prior=TinyPartsPrior())``).
"""

from __future__ import annotations

import dataclasses

import torch

from ..prior import LinearModel
from ..types import MeshTopology
from .tiny_prior import TinyPrior, _model_version, make_tiny_linear_model

__all__ = ["two_part_topology", "make_two_part_linear_model", "TinyPartsPrior", "TWO_PART_TILE_NAMES",
           "SHELL_SCALE", "HOUSE_VERTICES", "SHELL_VERTICES"]

#: tile -> part of the two-part topology
TWO_PART_TILE_NAMES = {1001: "body", 1002: "body", 1003: "shell"}
#: how far out the shell lies: (x, y, z) scale about the floor's centre
SHELL_SCALE = (1.1, 1.1, 1.05)
HOUSE_VERTICES = 9
SHELL_VERTICES = 9
# Shell polygons: the house's walls and roof (polygons 1..8) on the shell's own vertices.
_SHELL_FROM_POLYGONS = range(1, 9)


def _shell_uvs(uvs: torch.Tensor) -> torch.Tensor:
    """The house's UVs moved into tile 1003: walls (tile 1001) to its lower half, roof (1002) to its upper."""
    u, v = uvs[:, 0], uvs[:, 1]
    roof = u >= 1.0
    return torch.stack([torch.where(roof, u + 1.0, u + 2.0), torch.where(roof, 0.5 + 0.5 * v, 0.5 * v)], dim=1)


def _with_shell(topology: MeshTopology) -> MeshTopology:
    sizes = topology.polygon_sizes.tolist()
    starts = [0]
    for size in sizes:
        starts.append(starts[-1] + size)
    corners = [c for p in _SHELL_FROM_POLYGONS for c in range(starts[p], starts[p + 1])]
    corners = torch.tensor(corners)
    shell_sizes = topology.polygon_sizes[list(_SHELL_FROM_POLYGONS)]
    uv_count, polygon_count = len(topology.uvs), len(sizes)
    shell_triangles = torch.isin(topology.triangle_polygon, torch.tensor(list(_SHELL_FROM_POLYGONS)))
    polygon_map = torch.full((polygon_count,), -1, dtype=torch.int64)
    polygon_map[list(_SHELL_FROM_POLYGONS)] = torch.arange(len(_SHELL_FROM_POLYGONS)) + polygon_count
    n = topology.num_vertices
    deltas = topology.expression_deltas
    return dataclasses.replace(
        topology,
        triangles=torch.cat([topology.triangles, topology.triangles[shell_triangles] + n]),
        polygon_sizes=torch.cat([topology.polygon_sizes, shell_sizes]),
        polygon_vertices=torch.cat([topology.polygon_vertices, topology.polygon_vertices[corners] + n]),
        uvs=torch.cat([topology.uvs, _shell_uvs(topology.uvs)]),
        polygon_uvs=torch.cat([topology.polygon_uvs, topology.polygon_uvs[corners] + uv_count]),
        triangle_uvs=torch.cat([topology.triangle_uvs, topology.triangle_uvs[shell_triangles] + uv_count]),
        triangle_polygon=torch.cat([topology.triangle_polygon,
                                    polygon_map[topology.triangle_polygon[shell_triangles]]]),
        num_vertices=2 * n,
        skin_joints=torch.cat([topology.skin_joints, topology.skin_joints]),
        skin_weights=torch.cat([topology.skin_weights, topology.skin_weights]),
        expression_deltas=None if deltas is None else torch.cat([deltas, deltas], dim=1),
        tile_names=dict(TWO_PART_TILE_NAMES))


def make_two_part_linear_model(seed: int = 0) -> LinearModel:
    """The tiny prior's model with the shell part (module docstring): 18 vertices, 3 tiles, 2 parts."""
    house = make_tiny_linear_model(seed)
    scale = torch.tensor(SHELL_SCALE, dtype=house.mean.dtype)
    return LinearModel(
        mean=torch.cat([house.mean, house.mean * scale]),
        basis=torch.cat([house.basis, house.basis * scale], dim=1),
        lower=house.lower, upper=house.upper, topology=_with_shell(house.topology),
        joint_mean=house.joint_mean, joint_basis=house.joint_basis,
        metadata={**house.metadata, "name": "tiny_parts", "source": "morph.testing.parts"})


def two_part_topology(seed: int = 0) -> MeshTopology:
    """The two-part topology of the module docstring (house ``body`` + ``shell``), rigged, with expressions."""
    return make_two_part_linear_model(seed).topology


class TinyPartsPrior(TinyPrior):
    """The tiny house with its shell (``morph.testing.parts``) as geometry plugin ``tiny_parts``."""

    name = "tiny_parts"
    description = "Tiny synthetic rigged prior made of two parts (house 'body' and 'shell'): 18 vertices, 3 UDIM tiles."

    def load_model(self, config) -> tuple[LinearModel, str]:
        model = make_two_part_linear_model(config.seed)
        return model, _model_version(model)
