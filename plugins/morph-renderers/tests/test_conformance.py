"""Both built-in renderers pass the renderer conformance suite, found through their entry points."""

from __future__ import annotations

from morph.registry import get_plugin_class
from morph.testing import RendererTests


class TestTorchRenderer(RendererTests):
    plugin = get_plugin_class("renderer", "torch")


class TestTorchRendererInSmallChunks(RendererTests):
    """The bounded-memory path: many candidate chunks must give the same rasters."""

    plugin = get_plugin_class("renderer", "torch")
    config_overrides = {"max_candidates": 512}


class TestTorchRendererTorchKernel(RendererTests):
    """The vectorised torch formulation on the CPU (CUDA's path; the CPU default is numba's loops)."""

    plugin = get_plugin_class("renderer", "torch")
    config_overrides = {"kernel": "torch"}


class TestModernGLRenderer(RendererTests):
    plugin = get_plugin_class("renderer", "moderngl")
