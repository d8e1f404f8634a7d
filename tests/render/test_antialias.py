"""Silhouette-edge antialiasing: half-edge twins, which pixels it touches, what it gives coverage."""

from __future__ import annotations

import pytest
import torch

from morph import kernels
from morph.kernels import torch_formulations
from morph.render.antialias import half_edges, silhouette_antialias, silhouette_pairs
from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from morph.render.meshes import icosphere


def test_every_half_edge_of_a_closed_mesh_has_a_twin_and_open_edges_have_none():
    _, faces = icosphere(2)
    twins = half_edges(faces, int(faces.max()) + 1).twin_face
    assert (twins >= 0).all()
    start, end = faces, faces[:, [1, 2, 0]]
    for face, k in ((0, 0), (17, 2), (300, 1)):
        twin = twins[face, k]
        assert ((start[twin] == end[face, k]) & (end[twin] == start[face, k])).any()
    open_twins = half_edges(faces[1:], int(faces.max()) + 1).twin_face
    assert (open_twins < 0).sum() == 3  # the hole left by the removed face


def _sphere_view(size: int):
    verts, faces = icosphere(3)
    cameras = orbit_cameras([20.0], 10.0, 40.0, 2.2)
    clip = project_to_clip(verts * 0.5, cameras.world_to_clip)
    return clip, faces, size


def test_only_pixels_next_to_the_silhouette_change(renderer):
    clip, faces, size = _sphere_view(64)
    raster = renderer.rasterize(clip, faces, (size, size), cull_backfaces=True)
    coverage = raster.mask[..., None].float()
    alpha = silhouette_antialias(coverage, clip, faces, half_edges(faces, clip.shape[1]), raster, cull_backfaces=True)
    changed = (alpha != coverage)[0, ..., 0]
    mask = raster.mask[0].float()[None, None]
    boundary = torch.nn.functional.max_pool2d(mask, 3, 1, 1) != -torch.nn.functional.max_pool2d(-mask, 3, 1, 1)
    assert changed.any() and not (changed & ~boundary[0, 0]).any()
    assert (alpha >= 0).all() and (alpha <= 1).all()


def test_background_colour_blends_into_the_silhouette(renderer):
    clip, faces, size = _sphere_view(48)
    raster = renderer.rasterize(clip, faces, (size, size), cull_backfaces=True)
    image = torch.where(raster.mask[..., None], torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 0.0, 1.0]))
    blended = silhouette_antialias(image, clip, faces, half_edges(faces, clip.shape[1]), raster, cull_backfaces=True)
    mixed = (blended[..., 0] > 0.01) & (blended[..., 2] > 0.01)
    assert mixed.sum() > 10
    assert torch.allclose(blended.sum(-1), torch.ones(()))  # a convex blend of the two colours


def test_a_shrinking_mesh_gets_a_gradient_toward_its_target(renderer):
    verts, faces = icosphere(3)
    cameras = orbit_cameras([0.0], 0.0, 40.0, 2.2)
    target = renderer.rasterize(project_to_clip(verts * 0.45, cameras.world_to_clip), faces, (48, 48), True)
    scale = torch.tensor(0.4, requires_grad=True)
    clip = project_to_clip(verts * scale, cameras.world_to_clip)
    raster = renderer.rasterize(clip, faces, (48, 48), True)
    edges = half_edges(faces, clip.shape[1])
    alpha = silhouette_antialias(raster.mask[..., None].float(), clip, faces, edges, raster, True)
    ((alpha[..., 0] - target.mask.float()) ** 2).sum().backward()
    assert scale.grad < 0  # growing reduces the silhouette mismatch


def test_depth_tolerance_keeps_occluded_edges_out(renderer):
    """A small sphere behind a big one: its silhouette edges are hidden and must not blend."""
    verts, faces = icosphere(3)
    cameras = orbit_cameras([0.0], 0.0, 40.0, 3.0)
    front = verts * 0.5 + torch.tensor([0.0, -0.6, 0.0])
    back = verts * 0.2 + torch.tensor([0.0, 0.8, 0.0])
    both = torch.cat([front, back])
    faces_both = torch.cat([faces, faces + verts.shape[0]])
    center, scale = normalization(both)
    clip = project_to_clip(normalize_vertices(both, center, scale), cameras.world_to_clip)
    raster = renderer.rasterize(clip, faces_both, (64, 64), cull_backfaces=True)
    coverage = raster.mask[..., None].float()
    alone = renderer.rasterize(clip[:, : verts.shape[0]], faces, (64, 64), cull_backfaces=True)
    with_back = silhouette_antialias(coverage, clip, faces_both, half_edges(faces_both, clip.shape[1]), raster, True)
    front_only = silhouette_antialias(alone.mask[..., None].float(), clip[:, : verts.shape[0]], faces,
                                      half_edges(faces, verts.shape[0]), alone, True)
    assert torch.equal(raster.mask, alone.mask)  # the back sphere is fully hidden
    assert torch.allclose(with_back, front_only)


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
@pytest.mark.parametrize("cull", [True, False])
def test_the_compiled_search_finds_the_torch_paths_pairs_and_gradients(renderer, cull):
    from morph.render.meshes import probe_mesh

    verts, topology = probe_mesh(4, 3)
    triangles = topology.triangles
    if not cull:  # an open mesh: its boundary edges are silhouettes from both sides
        triangles = triangles[40:]
    verts = verts.clone().requires_grad_(True)
    cameras = orbit_cameras([0.0, 75.0, 180.0], 15.0, 40.0, 1.6)
    center, scale = normalization(verts.detach())
    clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip)
    raster = renderer.rasterize(clip.detach(), triangles, (70, 90), cull_backfaces=cull)
    edges = half_edges(triangles, clip.shape[1])
    assert kernels.resolve("silhouette_pairs", clip.device, clip.dtype) == "cpu"  # the compiled search is the one compared
    assert kernels.implementation("silhouette_pairs", clip, triangles, edges, raster, cull, 0.06) \
        is kernels.kernel("silhouette_pairs").cpu  # and it serves these arguments
    compiled = silhouette_pairs(clip, triangles, edges, raster, cull_backfaces=cull)
    with torch_formulations():
        vectorised = silhouette_pairs(clip, triangles, edges, raster, cull_backfaces=cull)
    assert compiled.inside.numel() > 50
    for name in ("inside", "outside", "amount"):
        assert torch.equal(getattr(compiled, name), getattr(vectorised, name)), name
    weights = torch.rand(compiled.amount.shape[0], generator=torch.Generator().manual_seed(0))
    ours, = torch.autograd.grad((compiled.amount * weights).sum(), verts, retain_graph=True)
    theirs, = torch.autograd.grad((vectorised.amount * weights).sum(), verts)
    assert torch.allclose(ours, theirs, rtol=1e-5, atol=1e-6 * theirs.abs().max().item())
