"""The equivalence test cases of the core's ops: small seeded inputs each kernel is compared on.

Every registration names its builder here (``Kernel.case``); ``tests/kernels/test_equivalence.py``
runs each op's reference and its CPU kernel on them and compares values and gradients. The
inputs exercise what the kernels special-case: several views, both sides of a relu or a clamp,
dense and hashed hash-grid levels, more points than one chunk, silhouette pairs.

The scenes are rasterized by the installed ``torch`` renderer (the default ``renderer``).
"""

from __future__ import annotations

import torch

from .registry import KernelCase

__all__ = ["sigmoid_mlp", "hashgrid_encode", "barycentrics", "interpolate", "vertex_normals",
           "lambertian_shading", "silhouette_pairs", "upsample_background", "composite"]


def _generator(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _scene(cull: bool = True):
    """(clip [2, N, 4] float32 requiring grad, triangles [F, 3], raster, cameras) of the probe mesh at 40 × 48."""
    from ..config import create_plugin, resolve_config
    from ..render.cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
    from ..render.meshes import probe_mesh

    verts, topology = probe_mesh(3, 2)
    cameras = orbit_cameras([10.0, 200.0], 10.0, 40.0, 1.6)
    center, scale = normalization(verts)
    clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip).float()
    renderer = create_plugin(resolve_config(), "renderer")
    raster = renderer.rasterize(clip, topology.triangles, (40, 48), cull_backfaces=cull)
    return clip.requires_grad_(True), topology.triangles, raster, cameras


def _fragments(clip, triangles, raster):
    from ..render.barycentrics import _barycentrics_reference

    return _barycentrics_reference(clip.detach(), triangles, raster)


def sigmoid_mlp() -> KernelCase:
    """An albedo-like MLP (8 inputs, 16 hidden, rgb) on more points than one chunk of the backward."""
    torch.manual_seed(0)
    mlp = torch.nn.Sequential(torch.nn.Linear(8, 16), torch.nn.ReLU(inplace=True), torch.nn.Linear(16, 3))
    x = (torch.randn(5000, 8, generator=_generator(1)) * 2).requires_grad_(True)
    return KernelCase(args=(mlp, x), grad=(1,), parameters=tuple(mlp.parameters()), rtol=1e-4, atol=1e-5,
                      thread_identical=True)


def hashgrid_encode() -> KernelCase:
    """Dense and hashed levels, a random table (the default initialisation hides differences)."""
    from ..render.hashgrid import HashGridEncoding

    encoding = HashGridEncoding(levels=6, base_resolution=8, log2_table_size=12)
    with torch.no_grad():
        encoding.table.copy_(torch.randn(encoding.table.shape, generator=_generator(2)))
    points = torch.rand(3000, 3, generator=_generator(3)).requires_grad_(True)
    return KernelCase(args=(encoding, points), grad=(1,), parameters=(encoding.table,), rtol=1e-4, atol=1e-5,
                      thread_identical=True)


def barycentrics() -> KernelCase:
    clip, triangles, raster, _ = _scene()
    return KernelCase(args=(clip, triangles, raster), grad=(0,), rtol=1e-4, atol=1e-5,
                      outputs=lambda f: (f.pixel, f.view, f.triangle, f.corners, f.bary))


def interpolate() -> KernelCase:
    clip, triangles, raster, _ = _scene()
    fragments = _fragments(clip, triangles, raster)
    attributes = torch.randn(clip.shape[1], 6, generator=_generator(4)).requires_grad_(True)
    bary = fragments.bary.detach().requires_grad_(True)
    return KernelCase(args=(attributes, fragments.corners, bary), grad=(0, 2), rtol=1e-4, atol=1e-5)


def vertex_normals() -> KernelCase:
    from ..render.meshes import probe_mesh

    verts, topology = probe_mesh(3, 2)
    views = torch.stack([verts, verts * 1.1 + 0.01 * torch.randn(verts.shape, generator=_generator(5))])
    return KernelCase(args=(views.float().requires_grad_(True), topology.triangles), grad=(0,), rtol=1e-4, atol=1e-5)


def lambertian_shading() -> KernelCase:
    """Points of 3 views with their view's light and eye; normals facing either way (the flip)."""
    generator = _generator(6)
    normals = torch.randn(500, 3, generator=generator).requires_grad_(True)
    points = (torch.randn(500, 3, generator=generator) * 0.3).requires_grad_(True)
    light, eye = torch.randn(3, 3, generator=generator) * 2, torch.randn(3, 3, generator=generator) * 3
    view = torch.randint(0, 3, (500,), generator=generator)
    return KernelCase(args=(normals, points, light, eye, 0.3, 0.7, view), grad=(0, 1), rtol=1e-4, atol=1e-5)


def silhouette_pairs() -> KernelCase:
    from ..render.antialias import half_edges

    clip, triangles, raster, _ = _scene()
    return KernelCase(args=(clip, triangles, half_edges(triangles, clip.shape[1]), raster, True, 0.06), grad=(0,),
                      rtol=1e-5, atol=1e-6, thread_identical=True, outputs=lambda p: (p.inside, p.outside, p.amount))


def upsample_background() -> KernelCase:
    grid = torch.rand(2, 6, 5, 3, generator=_generator(7)).requires_grad_(True)
    return KernelCase(args=(grid, 24, 20), grad=(0,), rtol=1e-5, atol=1e-6, thread_identical=True)


def composite() -> KernelCase:
    """Fragment colours over a solid colour, blended across the scene's silhouette pairs."""
    from ..render.antialias import _silhouette_pairs_reference, half_edges

    clip, triangles, raster, cameras = _scene()
    fragments = _fragments(clip, triangles, raster)
    pairs = _silhouette_pairs_reference(clip.detach(), triangles, half_edges(triangles, clip.shape[1]), raster,
                                        True, 0.06)
    color = torch.rand(fragments.pixel.shape[0], 3, generator=_generator(8)).requires_grad_(True)
    backdrop = torch.tensor([0.2, 0.5, 0.9], requires_grad=True)
    return KernelCase(args=(color, backdrop, fragments, cameras, pairs), grad=(0, 1), rtol=1e-4, atol=1e-5)
