"""Meshes written by other tools become a morph topology with UDIM textures (before any rendering)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from morph.errors import InvalidMeshError
from morph.io.color_atlas import bake_corner_colors
from morph.io.mesh_file import GREY_ALBEDO, load_mesh_file


def sample_bilinear(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """[H, W, 3] uint8 texture at UVs [P, 2] (v up, row 0 = top) -> [P, 3] in [0, 1]."""
    image = torch.from_numpy(texture).permute(2, 0, 1)[None].double() / 255
    grid = torch.from_numpy(np.stack([2 * uv[:, 0] - 1, 1 - 2 * uv[:, 1]], axis=-1))[None, None]
    return torch.nn.functional.grid_sample(image, grid, align_corners=False)[0, :, 0].T.numpy()


def test_baked_corner_colours_interpolate_linearly_inside_each_triangle():
    rng = np.random.default_rng(0)
    corner_colors = 0.25 + 0.5 * rng.random((7, 3, 3))  # mid-range: the extrapolated pixels are not clipped
    atlas, corner_uvs = bake_corner_colors(corner_colors)
    weights = rng.dirichlet(np.ones(3), size=50)  # anywhere in the triangle, edges included
    for colors, uvs in zip(corner_colors, corner_uvs.astype(np.float64)):
        got = sample_bilinear(atlas, weights @ uvs)
        assert np.abs(got - weights @ colors).max() <= 1 / 255  # uint8 rounding only


def textured_box(factor=(255, 255, 255, 255)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(1.0, 2.0, 0.5))
    image = Image.fromarray(np.full((8, 8, 3), (200, 100, 50), dtype=np.uint8))
    material = trimesh.visual.material.PBRMaterial(baseColorTexture=image, baseColorFactor=list(factor))
    box.visual = trimesh.visual.TextureVisuals(uv=np.full((len(box.vertices), 2), 0.3), material=material)
    return box


def test_a_glb_scene_keeps_each_parts_albedo_on_its_own_tile(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=1)
    sphere.visual.vertex_colors = np.tile([10, 200, 30, 255], (len(sphere.vertices), 1)).astype(np.uint8)
    sphere.apply_translation([3.0, 0.0, 0.0])
    bare = trimesh.creation.cylinder(radius=0.5, height=1.0)
    bare.apply_translation([0.0, 0.0, -3.0])
    path = tmp_path / "scene.glb"
    trimesh.Scene([textured_box(), sphere, bare]).export(path)

    mesh = load_mesh_file(path)
    assert sorted(mesh.albedo_sources) == ["grey", "texture", "vertex colours"]
    assert mesh.topology.udim_tiles == [1001, 1002, 1003]
    assert mesh.topology.num_triangles == 12 + len(sphere.faces) + len(bare.faces)
    expected = {"texture": (200, 100, 50), "vertex colours": (10, 200, 30), "grey": (GREY_ALBEDO * 255,) * 3}
    uvs = mesh.topology.uvs.double().numpy()
    for source, tile in zip(mesh.albedo_sources, (1001, 1002, 1003)):
        on_tile = uvs[(np.floor(uvs[:, 0]) == tile - 1001)]
        albedo = sample_bilinear(mesh.textures[tile], on_tile - np.floor(on_tile))
        assert np.abs(albedo * 255 - np.array(expected[source])).max() <= 0.5, source


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_y_up_files_become_morph_z_up(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    trimesh.creation.box(extents=(1.0, 2.0, 0.5)).export(path)  # tallest along the file's +y
    extents = lambda verts: tuple(np.round((verts.max(0).values - verts.min(0).values).tolist(), 6))
    assert extents(load_mesh_file(path).verts_world) == (1.0, 0.5, 2.0)
    assert extents(load_mesh_file(path, up="z").verts_world) == (1.0, 2.0, 0.5)


def test_base_colour_factor_multiplies_the_texture(tmp_path):
    path = tmp_path / "box.glb"
    textured_box(factor=(128, 255, 255, 255)).export(path)
    texture = load_mesh_file(path).textures[1001]
    assert tuple(texture[0, 0]) == (100, 100, 50)


def test_unreadable_and_empty_files_are_named(tmp_path):
    bad = tmp_path / "broken.glb"
    bad.write_bytes(b"glTF but not really")
    with pytest.raises(InvalidMeshError, match="broken.glb"):
        load_mesh_file(bad)
    with pytest.raises(InvalidMeshError, match="does not exist"):
        load_mesh_file(tmp_path / "missing.obj")
