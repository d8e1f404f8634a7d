"""Fixtures of the rendering tests: the torch rasterizer and small probe meshes."""

from __future__ import annotations

import pytest

from morph.render.meshes import probe_mesh
from morph_renderers.torch_raster import TorchRenderer


@pytest.fixture(scope="session")
def renderer():
    return TorchRenderer()


@pytest.fixture(scope="session")
def small_mesh():
    """(verts [N, 3] world, topology) with 1,600 triangles."""
    return probe_mesh(3, 2)
