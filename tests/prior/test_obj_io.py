"""The builder's OBJ reader keeps quads, per-corner UVs, file vertex order and groups."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import InvalidMeshError
from morph.prior import read_obj, read_obj_vertices
from morph.testing.tiny_prior import make_tiny_linear_model

from .conftest import obj_text

# A quad and a triangle sharing an edge, a UV seam on vertex 2 (two vt for one v), groups,
# normals in one corner form and a negative (relative) index in another.
SEAM_OBJ = """# test
mtllib x.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0.5 0 1 0 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vt 0.5 0.5
vn 0 0 1
g left
usemtl a
f 1/1/1 2/2/1 3/3/1 4/4/1
g right
s off
f 2/2 5/5 -3/5
"""


def test_reads_quads_triangles_and_per_corner_uvs(tmp_path):
    path = tmp_path / "seam.obj"
    path.write_text(SEAM_OBJ)
    mesh = read_obj(path)
    assert mesh.num_vertices == 5
    assert mesh.polygon_sizes.tolist() == [4, 3]
    assert mesh.polygon_vertices.tolist() == [0, 1, 2, 3, 1, 4, 2]
    assert mesh.polygon_uvs.tolist() == [0, 1, 2, 3, 1, 4, 4]  # vertex 2 has UV 2 in the quad, 4 in the triangle
    assert mesh.uvs.shape == (5, 2)
    np.testing.assert_array_equal(mesh.vertices[4], [2, 0.5, 0])  # vertex colours ignored
    assert mesh.groups["left"].tolist() == [0, 1, 2, 3]
    assert mesh.groups["right"].tolist() == [1, 2, 4]


def test_round_trip_of_a_prior_topology(tmp_path):
    model = make_tiny_linear_model()
    path = tmp_path / "house.obj"
    path.write_text(obj_text(model.mean, model.topology))
    mesh = read_obj(path)
    topo = model.topology
    assert torch.equal(torch.from_numpy(mesh.polygon_sizes), topo.polygon_sizes)
    assert torch.equal(torch.from_numpy(mesh.polygon_vertices), topo.polygon_vertices)
    assert torch.equal(torch.from_numpy(mesh.polygon_uvs), topo.polygon_uvs)
    np.testing.assert_allclose(mesh.uvs, topo.uvs.numpy(), atol=1e-7)
    np.testing.assert_allclose(read_obj_vertices(path), model.mean.numpy(), atol=1e-7)


def test_ngons_are_fan_split(tmp_path):
    path = tmp_path / "pentagon.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1.5 1 0\nv 0.5 1.5 0\nv -0.5 1 0\nf 1 2 3 4 5\n")
    mesh = read_obj(path)
    assert mesh.polygon_sizes.tolist() == [3, 3, 3]
    assert mesh.polygon_vertices.tolist() == [0, 1, 2, 0, 2, 3, 0, 3, 4]
    assert mesh.polygon_uvs is None and mesh.ngons_split == 1


@pytest.mark.parametrize("text, message", [
    ("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite vertex coordinates (first at vertex 2"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "has no faces"),
    ("vt 0 0\nf 1 2 3\n", "has no vertices"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "face refers to vertex 4, but the file has 3"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nf 1/1 2/1 3/1\nf 2 4 3\n", "some face corners have UV"),
    ("v 0 0\nf 1 1 1\n", "malformed 'v' line"),
])
def test_bad_files_raise_invalid_mesh_error_naming_the_problem(tmp_path, text, message):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(InvalidMeshError, match="bad.obj") as info:
        read_obj(path)
    assert message in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(InvalidMeshError, match="cannot read OBJ file"):
        read_obj(tmp_path / "absent.obj")


def test_materials_and_the_fast_vertex_path(tmp_path):
    """The one reader also keeps each polygon's ``usemtl`` and the MTL's textures; the contiguous
    ``v`` block parses to the same array as the line-by-line reader."""
    (tmp_path / "m.mtl").write_text("newmtl red\nmap_Kd red.png\nnewmtl blue\nKd 0 0 1\n")
    path = tmp_path / "m.obj"
    path.write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n"
                    "usemtl red\nf 1 2 3\nusemtl blue\nf 2 4 3\n")
    mesh = read_obj(path)
    assert mesh.polygon_materials == ["red", "blue"] and mesh.material_textures == {"red": "red.png"}
    np.testing.assert_array_equal(read_obj_vertices(path), mesh.vertices)
    np.testing.assert_array_equal(read_obj_vertices(path, path.read_bytes()), mesh.vertices)
    scattered = tmp_path / "s.obj"  # v lines interleaved with others: the line-by-line path
    scattered.write_text("v 0 0 0\nvt 0 0\nv 1 0 0 0.5 0.5 0.5\nv 0 1 0\nf 1 2 3\n")
    np.testing.assert_array_equal(read_obj_vertices(scattered), [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(InvalidMeshError, match="non-finite"):
        read_obj_vertices(tmp_path / "n.obj", b"v 0 0 nan\nv 1 0 0\nf 1 2 1\n")
