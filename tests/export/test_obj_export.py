"""OBJ + MTL export: the prior's polygons, UVs and per-corner indices survive untouched."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from morph.errors import InvalidMeshError, MorphError
from morph.export import polygon_tiles, write_obj
from morph.io.obj import read_obj
from morph.testing.tiny_prior import TinyPrior


@pytest.fixture(scope="module")
def prior():
    return TinyPrior()


@pytest.fixture(scope="module")
def verts(prior):
    return prior.vertices(torch.tensor([[0.5, -0.3, 0.2, 0.1]]))[0]


@pytest.fixture
def written(tmp_path, prior, verts):
    obj_path, mtl_path = write_obj(tmp_path / "mesh.obj", verts, prior.topology)
    return obj_path, mtl_path, read_obj(obj_path)


def test_face_list_equals_the_priors_with_quads_kept(written, prior):
    mesh = written[2]
    topology = prior.topology
    assert np.array_equal(mesh.polygon_sizes, topology.polygon_sizes.numpy())
    assert int((mesh.polygon_sizes == 4).sum()) == topology.num_quads == 5
    assert np.array_equal(mesh.polygon_vertices, topology.polygon_vertices.numpy())
    assert np.array_equal(mesh.polygon_uvs, topology.polygon_uvs.numpy())


def test_vt_equal_the_priors_including_udim_offsets(written, prior):
    uvs = written[2].uvs
    assert np.array_equal(uvs.astype(np.float32), prior.topology.uvs.numpy())
    assert uvs[:, 0].max() > 1.0  # tile 1002 keeps its u offset


def test_vertices_round_trip_exactly(written, verts):
    assert np.array_equal(written[2].world_vertices().astype(np.float32), verts.numpy())


def test_file_is_y_up_so_importers_stand_the_mesh_upright(written, verts, prior):
    loaded = trimesh.load(written[0], force="mesh")  # trimesh reads OBJ as is (no axis change)
    world = verts.numpy()
    assert np.isclose(loaded.vertices[:, 1].max(), world[:, 2].max())  # morph up (z) is OBJ up (y)
    assert np.isclose(loaded.vertices[:, 2].max(), -world[:, 1].min())  # morph front (−y) faces OBJ +z
    assert len(loaded.faces) == prior.topology.num_triangles


def test_one_material_per_tile_with_its_texture(written, prior):
    mesh = written[2]
    tiles = polygon_tiles(prior.topology)
    assert mesh.polygon_materials == [f"udim_{t}" for t in tiles]
    assert mesh.material_textures == {"udim_1001": "textures/albedo.1001.png",
                                      "udim_1002": "textures/albedo.1002.png"}


def test_up_axis_z_writes_the_world_frame(tmp_path, prior, verts):
    obj_path, _ = write_obj(tmp_path / "z.obj", verts, prior.topology, up_axis="z")
    raw = np.array([[float(x) for x in line.split()[1:]] for line in obj_path.read_text().splitlines()
                    if line.startswith("v ")], dtype=np.float32)
    assert np.array_equal(raw, verts.numpy())
    assert np.array_equal(read_obj(obj_path).world_vertices(up_axis="z").astype(np.float32), verts.numpy())


def test_custom_texture_paths_go_into_the_mtl(tmp_path, prior, verts):
    _, mtl_path = write_obj(tmp_path / "m.obj", verts, prior.topology,
                            material_for_tile={1001: "skin.png", 1002: "roof.png"})
    assert "map_Kd skin.png" in mtl_path.read_text() and "map_Kd roof.png" in mtl_path.read_text()


def test_bad_input_names_the_problem_and_writes_nothing(tmp_path, prior, verts):
    with pytest.raises(InvalidMeshError, match=r"\[9, 3\]"):
        write_obj(tmp_path / "a.obj", verts[:5], prior.topology)
    broken = verts.clone()
    broken[0, 0] = float("nan")
    with pytest.raises(InvalidMeshError, match="non-finite"):
        write_obj(tmp_path / "b.obj", broken, prior.topology)
    with pytest.raises(MorphError, match=r"UDIM tiles \[1002\]"):
        write_obj(tmp_path / "c.obj", verts, prior.topology, material_for_tile={1001: "a.png"})
    assert list(tmp_path.iterdir()) == []
