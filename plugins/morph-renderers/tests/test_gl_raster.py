"""The moderngl renderer: reports its GL renderer, fails clearly without EGL, keeps its context."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import pytest
import torch

from morph.errors import RendererUnavailableError
from morph.testing.renderer import clip_from_ndc
from morph_renderers.gl_raster import ModernGLRenderer


def test_a_missing_egl_library_raises_with_the_install_hint():
    renderer = ModernGLRenderer(ModernGLRenderer.Config(libegl="libEGL_absent_for_test.so.1"))
    with pytest.raises(RendererUnavailableError) as error:
        renderer.rasterize(clip_from_ndc([[0, 0], [1, 0], [0, 1]], 2.0)[None], torch.tensor([[0, 1, 2]]), (8, 8))
    message = str(error.value)
    assert "libEGL_absent_for_test.so.1" in message
    assert "apt-get install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri" in message
    assert "renderer.name=torch" in message


def test_reports_the_gl_renderer_and_reuses_one_context():
    renderer = ModernGLRenderer()
    try:
        name = renderer.gl_renderer
    except RendererUnavailableError as error:
        pytest.skip(str(error))
    assert isinstance(name, str) and name
    context = renderer._context()
    clip = clip_from_ndc([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]], 2.0)[None]
    renderer.rasterize(clip, torch.tensor([[0, 1, 2]]), (8, 8))
    renderer.rasterize(clip, torch.tensor([[0, 2, 1]]), (16, 12))
    assert renderer._context() is context


def test_context_is_created_lazily():
    renderer = ModernGLRenderer()
    assert renderer._ctx is None


_RASTERIZE_THEN_OPTIMISE = """
import torch
from morph.testing.renderer import clip_from_ndc
from morph_renderers.gl_raster import ModernGLRenderer
renderer = ModernGLRenderer()
clip = clip_from_ndc([[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]], 2.0)[None]
print(renderer.rasterize(clip, torch.tensor([[0, 1, 2]]), (8, 8)).mask.sum().item())
torch.optim.AdamW([torch.zeros(2, requires_grad=True)])  # imports torch._dynamo, which imports triton
print("optimiser built")
"""


@pytest.mark.skipif(importlib.util.find_spec("triton") is None, reason="triton is not installed")
def test_an_optimiser_can_be_built_after_rasterizing_on_llvmpipe():
    try:
        ModernGLRenderer().gl_renderer
    except RendererUnavailableError as error:
        pytest.skip(str(error))
    # in a fresh process: triton must not have been loaded before the GL context is created
    done = subprocess.run([sys.executable, "-c", _RASTERIZE_THEN_OPTIMISE], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]  # -11: Mesa's LLVM and triton's clashed
    assert done.stdout.split()[-2:] == ["optimiser", "built"]
