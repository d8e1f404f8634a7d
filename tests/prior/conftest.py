"""Tiny real shape sets for the builder: the tiny house topology, deformed along known directions."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from morph.prior import ShapeSet
from morph.testing.tiny_prior import make_tiny_linear_model

NUM_SHAPES = 12
RANK = 5  # the shapes vary along exactly this many directions


def joint_regressor(num_joints: int, num_vertices: int) -> torch.Tensor:
    """[J, N] fixed convex weights: joints are linear in the vertices."""
    weights = torch.rand(num_joints, num_vertices, generator=torch.Generator().manual_seed(7))
    return weights / weights.sum(dim=1, keepdim=True)


def house_shapes(num_shapes: int = NUM_SHAPES, rank: int = RANK, seed: int = 0) -> ShapeSet:
    """``num_shapes`` deformations of the tiny house spanning ``rank`` directions, with joints."""
    template = make_tiny_linear_model()
    generator = torch.Generator().manual_seed(seed)
    directions = 0.02 * torch.randn(rank, *template.mean.shape, generator=generator, dtype=torch.float64)
    weights = torch.randn(num_shapes, rank, generator=generator, dtype=torch.float64)
    vertices = template.mean.double() + torch.einsum("mr,rnc->mnc", weights, directions)
    regressor = joint_regressor(len(template.topology.joint_names), template.num_vertices).double()
    joints = torch.einsum("jn,mnc->mjc", regressor, vertices)
    return ShapeSet(vertices=vertices, topology=template.topology, joints=joints,
                    names=tuple(f"house{i:02d}.obj" for i in range(num_shapes)), metadata={"source": "test"})


def obj_text(vertices, topology) -> str:
    """Minimal OBJ of one shape: v, vt, and f v/vt per polygon (quads stay quads)."""
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in vertices.tolist()]
    lines += [f"vt {u:.9f} {v:.9f}" for u, v in topology.uvs.tolist()]
    corners, uvs = topology.polygon_vertices.tolist(), topology.polygon_uvs.tolist()
    start = 0
    for size in topology.polygon_sizes.tolist():
        lines.append("f " + " ".join(f"{corners[c] + 1}/{uvs[c] + 1}" for c in range(start, start + size)))
        start += size
    return "\n".join(lines) + "\n"


def write_shape_folder(folder: Path, shapes: ShapeSet) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, vertices in zip(shapes.names, shapes.vertices):
        (folder / name).write_text(obj_text(vertices, shapes.topology))
    return folder


@pytest.fixture
def shapes() -> ShapeSet:
    return house_shapes()


@pytest.fixture
def shape_folder(tmp_path, shapes) -> Path:
    return write_shape_folder(tmp_path / "shapes", shapes)
