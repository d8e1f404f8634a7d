"""The procedural probe mesh used by tests, benchmarks and third-party conformance runs."""

from __future__ import annotations

import torch

from morph.render.antialias import half_edges
from morph.render.meshes import icosphere, probe_mesh


def test_icosphere_is_closed_outward_and_counts_faces():
    verts, faces = icosphere(2)
    assert faces.shape == (320, 3) and torch.allclose(verts.norm(dim=1), torch.ones(()))
    corners = verts[faces]
    volume = (torch.linalg.cross(corners[:, 0], corners[:, 1]) * corners[:, 2]).sum() / 6
    assert volume > 4.0  # counter-clockwise seen from outside: positive volume near 4π/3
    assert (half_edges(faces, verts.shape[0]).twin_face >= 0).all()


def test_probe_mesh_faces_minus_y_with_a_nose_and_has_25k_triangles():
    verts, topology = probe_mesh()
    assert topology.num_triangles == 25600 and topology.udim_tiles == [1001, 1002]
    tip = verts[topology.vertex_groups["nose_tip"][0]]
    assert tip[1] == verts[:, 1].min() and tip[2] > 1.3  # the most forward point, on the head
    assert topology.uvs[topology.triangle_uvs].shape == (25600, 3, 2)
