"""The torch rasterizer: bounded memory gives identical rasters; CUDA matches CPU."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from morph.render.meshes import probe_mesh
from morph import kernels
from morph_renderers.torch_raster import TorchRenderer, rasterize, raster_kernel

needs_numba = pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")


def _clip():
    verts, topology = probe_mesh(4, 3)
    center, scale = normalization(verts)
    cameras = orbit_cameras([0.0, 120.0], 10.0, 40.0, 1.6)
    return project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip), topology.triangles


def _same(a, b) -> bool:
    return torch.equal(a.triangle_id, b.triangle_id) and torch.equal(a.depth, b.depth)


def test_chunked_candidates_give_the_same_raster():
    clip, triangles = _clip()
    with kernels.torch_formulations():  # the chunks bound the torch formulation's memory
        whole = rasterize(clip, triangles, (96, 80), max_candidates=1 << 30)
        chunked = rasterize(clip, triangles, (96, 80), max_candidates=100)
    assert torch.equal(whole.triangle_id, chunked.triangle_id) and torch.equal(whole.depth, chunked.depth)


def test_ties_go_to_the_lowest_triangle_id():
    clip, triangles = _clip()
    doubled = torch.cat([triangles, triangles])  # every triangle twice: same depth everywhere
    raster = TorchRenderer().rasterize(clip, doubled, (64, 64))
    assert (raster.triangle_id[raster.mask] < triangles.shape[0]).all()


def _awkward_clip(seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Random triangles of all sizes, partly off screen, some behind the camera, some degenerate."""
    generator = torch.Generator().manual_seed(seed)
    clip = torch.rand(2, 300, 4, generator=generator) * 2.4 - 1.2
    clip[..., 3] = torch.rand(2, 300, generator=generator) * 1.5 - 0.1  # some w <= 0
    clip[:, :40, 3] = 1.0
    clip[:, :40, :2] = torch.round(clip[:, :40, :2] * 16) / 16  # corners on pixel centres and edges
    triangles = torch.randint(0, 300, (500, 3), generator=generator)
    triangles[:20, 2] = triangles[:20, 1]  # zero-area triangles
    triangles = torch.cat([triangles, triangles[:50]])  # exact ties: the lower id must win
    return clip, triangles


@needs_numba
@pytest.mark.parametrize("cull", [False, True])
@pytest.mark.parametrize("resolution", [(64, 64), (37, 53)])
def test_the_numba_kernel_is_bit_identical_to_the_torch_one(cull, resolution):
    for clip, triangles in (_clip(), _awkward_clip(0), _awkward_clip(1)):
        compiled = rasterize(clip, triangles, resolution, cull, kernel="numba")
        with kernels.torch_formulations():
            assert raster_kernel(clip) == "torch"
            vectorised = rasterize(clip, triangles, resolution, cull)
        assert compiled.mask.any() and _same(compiled, vectorised)


@needs_numba
def test_the_numba_kernel_does_not_depend_on_the_thread_count():
    clip, triangles = _awkward_clip(2)
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = rasterize(clip, triangles, (64, 64), kernel="numba")
        torch.set_num_threads(2)
        two = rasterize(clip, triangles, (64, 64), kernel="numba")
    finally:
        torch.set_num_threads(threads)
    assert _same(one, two)


def test_auto_picks_numba_for_cpu_float32_and_names_bad_choices():
    clip, _ = _clip()
    assert raster_kernel(clip) == ("numba" if kernels.available("cpu") else "torch")
    assert raster_kernel(clip.double()) == "torch"  # the compiled loops are float32 only
    assert raster_kernel(clip, "torch") == "torch"  # renderer.kernel=torch: the registry's reference
    with pytest.raises(ConfigError, match="kernel='numba'"):
        raster_kernel(clip.double(), "numba")
    with pytest.raises(ConfigError, match="use auto, torch or numba"):
        TorchRenderer(TorchRenderer.Config(kernel="fast"))


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    clip, triangles = _clip()
    cpu = rasterize(clip, triangles, (128, 128))
    gpu = rasterize(clip.cuda(), triangles.cuda(), (128, 128))
    assert gpu.triangle_id.is_cuda
    assert (gpu.triangle_id.cpu() == cpu.triangle_id).float().mean() > 0.999
