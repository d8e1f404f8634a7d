"""The torch and OpenGL rasterizers see the same triangles on a dense closed mesh."""

from __future__ import annotations

import os

import pytest
import torch

from morph.errors import MorphError, RendererUnavailableError
from morph.registry import get_plugin_class
from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from morph.render.meshes import probe_mesh


@pytest.fixture(scope="module")
def renderers():
    torch_renderer = get_plugin_class("renderer", "torch")()
    gl_renderer = get_plugin_class("renderer", "moderngl")()
    try:
        _ = gl_renderer.gl_renderer  # creates the context, or says why it cannot
    except RendererUnavailableError as error:
        pytest.skip(str(error))
    return torch_renderer, gl_renderer


def _clip_of(verts: torch.Tensor) -> torch.Tensor:
    center, scale = normalization(verts)
    cameras = orbit_cameras([0.0, 90.0, 180.0, 270.0], 15.0, 40.0, 1.5)
    return project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip)


def _compare(renderers, verts, triangles, size, cull):
    torch_renderer, gl_renderer = renderers
    clip = _clip_of(verts)
    ours = torch_renderer.rasterize(clip, triangles, (size, size), cull_backfaces=cull)
    theirs = gl_renderer.rasterize(clip, triangles, (size, size), cull_backfaces=cull)
    both = ours.mask & theirs.mask
    iou = both.sum().item() / (ours.mask | theirs.mask).sum().item()
    same = ours.triangle_id == theirs.triangle_id
    agreement = same[both].float().mean().item()
    differ = both & ~same
    a, b = triangles[ours.triangle_id[differ]], triangles[theirs.triangle_id[differ]]
    share_vertex = (a[:, :, None] == b[:, None, :]).any(dim=(1, 2)).float().mean().item() if differ.any() else 1.0
    return agreement, iou, share_vertex


@pytest.mark.parametrize("size", [64, 256])
@pytest.mark.parametrize("cull", [False, True])
def test_renderers_agree_on_the_probe_mesh(renderers, size, cull):
    verts, topology = probe_mesh()  # 25,600 triangles: the density of the body prior
    agreement, iou, share_vertex = _compare(renderers, verts, topology.triangles, size, cull)
    assert agreement >= 0.98, f"same triangle id on only {agreement:.4f} of covered pixels"
    assert iou >= 0.999
    assert share_vertex >= 0.95, f"only {share_vertex:.3f} of the differences are between neighbours"


@pytest.fixture(scope="module")
def body_prior():
    """The body prior of the ``body`` plugin (its first build takes about a minute, then it is cached)."""
    if os.environ.get("MORPH_SKIP_BODY") == "1":
        pytest.skip("MORPH_SKIP_BODY=1")
    try:
        body_class = get_plugin_class("geometry", "body")
        prior = body_class(body_class.Config())
        verts = prior.vertices(torch.zeros(1, prior.num_coefficients))[0].detach()
    except (MorphError, ImportError) as error:
        pytest.skip(f"body prior not available here: {error}")
    return verts, prior.topology


@pytest.mark.slow
@pytest.mark.parametrize("size", [64, 256])
def test_renderers_agree_on_the_body_prior(renderers, body_prior, size):
    verts, topology = body_prior
    agreement, iou, share_vertex = _compare(renderers, verts, topology.triangles, size, True)
    assert agreement >= 0.98 and iou >= 0.999 and share_vertex >= 0.95


@pytest.mark.slow
def test_front_camera_sees_the_body_priors_nose_tip_and_back_camera_does_not(renderers, body_prior):
    verts, topology = body_prior
    if "nose_tip" not in topology.vertex_groups:
        pytest.skip("the body prior has no nose_tip vertex group")
    tip = int(topology.vertex_groups["nose_tip"][0])
    center, scale = normalization(verts)
    for renderer in renderers:
        for azimuth, visible in ((0.0, True), (180.0, False)):
            cameras = orbit_cameras([azimuth], 0.0, 20.0, 3.0)
            clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip)
            raster = renderer.rasterize(clip, topology.triangles, (512, 512), cull_backfaces=True)
            x, y, _, w = clip[0, tip].tolist()
            column, row = int((x / w + 1) * 256), int((1 - y / w) * 256)
            seen = raster.depth[0, row - 1:row + 2, column - 1:column + 2]
            assert bool(((seen - w).abs() < 0.005 * w).any()) is visible, (type(renderer).__name__, azimuth)


def test_ambient_occlusion_is_the_same_through_either_rasterizer(renderers):
    """The occlusion's depth maps rely on the z-buffer keeping the surface nearest the sky: by w (torch) and by
    NDC z (OpenGL) alike."""
    from morph.render.occlusion import vertex_occlusion
    from morph.testing.renderer import floor_and_wall

    verts, triangles, _ = floor_and_wall()
    ours, theirs = (vertex_occlusion(verts, triangles, renderer, resolution=256) for renderer in renderers)
    assert float((ours - theirs).abs().max()) < 0.02
    assert float(ours.min()) < 0.6  # the wall is seen by both
