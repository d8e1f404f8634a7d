"""The small scene the render ops' equivalence test cases rasterize (``Kernel.case`` builders).

Each render module registers its compiled kernels with a ``case=`` builder defined beside the op
(``tests/kernels/test_equivalence.py`` runs the reference and the kernel on it); the builders that
need rasterized fragments share this scene: the probe mesh seen from two orbit cameras at 40 × 48,
rasterized by the installed ``torch`` renderer with its default settings (``default_plugin``).
"""

from __future__ import annotations

import torch

from .cameras import normalization, normalize_vertices, orbit_cameras, project_to_clip
from .meshes import probe_mesh

__all__ = ["probe_scene", "seeded"]


def seeded(seed: int = 0) -> torch.Generator:
    """A CPU generator with ``seed``: every case draws its inputs from its own seed."""
    return torch.Generator().manual_seed(seed)


def probe_scene(cull: bool = True):
    """(verts_clip [2, N, 4] float32 requiring grad, triangles [F, 3], raster, cameras) of the probe
    mesh at 40 × 48 pixels, back faces culled when ``cull``."""
    verts, topology = probe_mesh(3, 2)
    cameras = orbit_cameras([10.0, 200.0], 10.0, 40.0, 1.6)
    center, scale = normalization(verts)
    clip = project_to_clip(normalize_vertices(verts, center, scale), cameras.world_to_clip).float()
    from ..config import default_plugin  # deferred: the config room composes render's sections

    renderer = default_plugin("renderer", "torch")
    raster = renderer.rasterize(clip, topology.triangles, (40, 48), cull_backfaces=cull)
    return clip.requires_grad_(True), topology.triangles, raster, cameras
