"""Seams that hold at a distance: at mip level 4 no sample along a UV seam reads the background."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import ConfigError
from morph.export.glb import write_glb
from morph.render.bake import GUTTER_TEXELS, bake_textures, bake_textures_with_masks, dilate, nearest_filled
from morph.export.seams import background_reads, gl_background_reads, gl_context, main, tiles_of_glb, tiles_of_topology
from morph.types import MeshTopology

SIZE = 256


def cube_with_six_islands(cells: int = 4) -> tuple[torch.Tensor, MeshTopology]:
    """A unit cube, each face a ``cells`` × ``cells`` grid of quads and its own UV island.

    The islands (0.2 × 0.2 of the tile) sit in a 3 × 2 grid of tile 1001: 34 texels apart across,
    77 texels apart up at 256 texels, so a 32-texel gutter leaves background between the rows.
    Every cube edge is a seam: its two faces have their own UVs.
    """
    axes = torch.eye(3)
    verts, triangles, uvs, triangle_uvs = [], [], [], []
    ticks = torch.linspace(-0.5, 0.5, cells + 1)
    grid_a, grid_b = torch.meshgrid(ticks, ticks, indexing="ij")
    for face in range(6):
        normal, sign = axes[face // 2], 1.0 if face % 2 == 0 else -1.0
        a, b = axes[(face // 2 + 1) % 3], axes[(face // 2 + 2) % 3]
        points = sign * 0.5 * normal + grid_a.reshape(-1, 1) * a + grid_b.reshape(-1, 1) * sign * b
        column, row = face % 3, face // 3
        local = torch.stack([grid_a.reshape(-1), grid_b.reshape(-1)], dim=1) + 0.5  # [0, 1]²
        uv = torch.tensor([(column + 0.5) / 3, (row + 0.5) / 2]) + (local - 0.5) * 0.2
        base = sum(len(v) for v in verts)
        index = torch.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1) + base
        quads = torch.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]], dim=-1).reshape(-1, 4)
        triangles.append(torch.cat([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
        verts.append(points)
        uvs.append(uv)
    verts = torch.cat(verts)
    corner_uvs = torch.cat(triangles)  # one UV per (face, grid point), the same numbering as the split vertices
    # weld the 3D vertices shared by two or three faces, so the cube's edges are seams, not cracks
    unique, weld = torch.unique(torch.round(verts * 1000).long(), dim=0, return_inverse=True)
    faces = weld[corner_uvs]
    topology = MeshTopology(
        triangles=faces, polygon_sizes=torch.full((len(faces),), 3), polygon_vertices=faces.reshape(-1),
        uvs=torch.cat(uvs), polygon_uvs=corner_uvs.reshape(-1), triangle_uvs=corner_uvs,
        triangle_polygon=torch.arange(len(faces)), num_vertices=len(unique))
    welded = torch.zeros(len(unique), 3).index_copy(0, weld, verts)
    return welded * 0.5 + torch.tensor([0.0, 0.0, 1.0]), topology


@pytest.fixture(scope="module")
def cube():
    return cube_with_six_islands()


def colour(points: torch.Tensor) -> torch.Tensor:
    return (points * 2 + 0.5).clamp(0, 1)


def _tiles(cube, renderer, padding):
    verts, topology = cube
    textures, masks = bake_textures_with_masks(topology, verts, colour, SIZE, renderer, padding=padding)
    return tiles_of_topology(topology, textures, masks)


def test_the_cube_has_seams_the_check_samples(cube):
    verts, topology = cube
    assert topology.num_vertices == 98 and len(topology.uvs) == 150  # 3D edges welded, UVs split along them


def test_the_old_four_texel_padding_reads_background_at_mip_level_4(cube, renderer):
    [report] = background_reads(_tiles(cube, renderer, padding=4), level=4)
    assert report.background > 0.2 * report.samples  # the check can fail: background bleeds into seams


def test_the_default_gutter_reads_no_background_at_mip_level_4(cube, renderer):
    [tile] = _tiles(cube, renderer, padding=GUTTER_TEXELS)
    assert not tile.mask.all()  # background remains between the island rows, so the check means something
    [report] = background_reads([tile], level=4)
    assert report.samples == 6 * 16 * 10 and report.background == 0  # 16 border edges per island, 10 points each
    [coarser] = background_reads([tile], level=5)  # 32 texels is sized for level 4, not beyond
    assert coarser.background > 0


def test_the_png_alone_gives_the_same_mask(cube, renderer):
    verts, topology = cube
    textures, masks = bake_textures_with_masks(topology, verts, colour, SIZE, renderer)
    [from_png] = tiles_of_topology(topology, textures)
    assert np.array_equal(from_png.mask, masks[1001])


def test_an_opengl_render_of_the_glb_at_mip_level_4_reads_no_background(cube, renderer, tmp_path, capsys):
    pytest.importorskip("moderngl")
    try:
        ctx = gl_context()  # loads triton first: an llvmpipe context before triton crashes later tests
    except Exception as error:  # glcontext raises bare Exceptions where EGL is missing
        pytest.skip(f"no headless OpenGL here: {error}")
    verts, topology = cube
    counts = {}
    for padding in (4, GUTTER_TEXELS):
        path = write_glb(tmp_path / f"padding{padding}.glb", verts, topology,
                         bake_textures(topology, verts, colour, SIZE, renderer, padding=padding))
        [report] = gl_background_reads(tiles_of_glb(path), level=4, ctx=ctx)
        counts[padding] = report.background
        assert report.samples > 0.05 * SIZE * SIZE  # the islands were drawn
    assert counts[4] > 0 and counts[GUTTER_TEXELS] == 0
    assert main([str(tmp_path / f"padding{GUTTER_TEXELS}.glb")]) == 0
    printed = capsys.readouterr().out
    assert "tile 1001, mip level 4" in printed and "0 of" in printed and "GL textureLod" in printed


def test_the_gutter_spreads_the_nearest_island_colour_by_chebyshev_distance():
    filled = torch.rand(64, 48, generator=torch.Generator().manual_seed(3)) > 0.995
    for reach in (1, 5, 32):
        _, within = nearest_filled(filled, reach)
        exact = torch.nn.functional.max_pool2d(filled[None, None].float(), 2 * reach + 1, 1, reach)[0, 0] > 0
        assert torch.equal(within, exact)
    image = torch.zeros(9, 9, 3)
    one = torch.zeros(9, 9, dtype=torch.bool)
    image[4, 4], one[4, 4] = torch.tensor([1.0, 0.5, 0.0]), True
    grown, grown_filled = dilate(image, one, 3)
    assert grown_filled.sum() == 49 and torch.allclose(grown[1, 7], torch.tensor([1.0, 0.5, 0.0]))


@pytest.mark.parametrize("padding", [-1, 2.5, True])
def test_a_bad_padding_names_the_setting(cube, renderer, padding):
    verts, topology = cube
    with pytest.raises(ConfigError, match="run.texture_padding=32"):
        bake_textures(topology, verts, colour, 32, renderer, padding=padding)


def test_a_one_colour_texture_is_named_not_counted(cube, renderer, tmp_path, capsys):
    verts, topology = cube
    grey = lambda p: torch.full((p.shape[0], 3), 0.5)  # noqa: E731  (an untrained field bakes about so)
    path = write_glb(tmp_path / "grey.glb", verts, topology, bake_textures(topology, verts, grey, 64, renderer))
    assert main([str(path), "--no-gl"]) == 0
    assert "tiles [1001] are (nearly) one colour" in capsys.readouterr().out
