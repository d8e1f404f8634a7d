"""The torch rasterizer: bounded memory gives identical rasters; CUDA matches CPU."""

from __future__ import annotations

import pytest
import torch

from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from morph.render.meshes import probe_mesh
from morph_renderers.torch_raster import TorchRenderer, rasterize


def _clip():
    verts, topology = probe_mesh(4, 3)
    center, scale = normalization(verts)
    cameras = orbit_cameras([0.0, 120.0], 10.0, 40.0, 1.6)
    return project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip), topology.triangles


def test_chunked_candidates_give_the_same_raster():
    clip, triangles = _clip()
    whole = rasterize(clip, triangles, (96, 80), max_candidates=1 << 30)
    chunked = rasterize(clip, triangles, (96, 80), max_candidates=100)
    assert torch.equal(whole.triangle_id, chunked.triangle_id) and torch.equal(whole.depth, chunked.depth)


def test_ties_go_to_the_lowest_triangle_id():
    clip, triangles = _clip()
    doubled = torch.cat([triangles, triangles])  # every triangle twice: same depth everywhere
    raster = TorchRenderer().rasterize(clip, doubled, (64, 64))
    assert (raster.triangle_id[raster.mask] < triangles.shape[0]).all()


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    clip, triangles = _clip()
    cpu = rasterize(clip, triangles, (128, 128))
    gpu = rasterize(clip.cuda(), triangles.cuda(), (128, 128))
    assert gpu.triangle_id.is_cuda
    assert (gpu.triangle_id.cpu() == cpu.triangle_id).float().mean() > 0.999
