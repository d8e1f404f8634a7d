"""``moderngl`` renderer: headless OpenGL through EGL, rendering triangle ids and view depth.

The context is created lazily on the first ``rasterize`` with ``backend="egl"`` (the default X11
backend fails headless) and reused. Each view is drawn into an integer target holding
(gl_PrimitiveID + 1, float bits of the view depth w); depth clamping replaces near/far clipping
so that, as the protocol says, only triangles with a corner at w <= 0 are lost (they are dropped
before drawing). On CPU-only machines Mesa's llvmpipe does the work (2–4× slower than the torch
rasterizer): there this renderer is a cross-check; with NVIDIA's EGL library it is
the GPU path. ``gl_renderer`` reports which one is in use.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from morph.errors import InvalidMeshError, RendererUnavailableError
from morph.types import RasterOutput

__all__ = ["ModernGLRenderer"]

INSTALL_HINT = ("install the system libraries (Debian/Ubuntu: apt-get install libegl1 libgl1 libegl-mesa0 "
                "libgl1-mesa-dri), or select the pure-torch renderer with renderer.name=torch")
_GL_DEPTH_CLAMP = 0x864F

_VERTEX_SHADER = """
#version 330
in vec4 in_clip;
void main() { gl_Position = in_clip; }
"""
_FRAGMENT_SHADER = """
#version 330
out ivec2 id_depth;
void main() { id_depth = ivec2(gl_PrimitiveID + 1, floatBitsToInt(1.0 / gl_FragCoord.w)); }
"""



def _load_triton_first() -> None:
    """Load triton's native library (if installed) before an OpenGL context exists.

    Mesa's llvmpipe and triton each carry their own LLVM: once an llvmpipe context is up,
    loading ``triton._C.libtriton`` crashes the process (a segmentation fault; reproduced with
    Debian's Mesa 22 / LLVM 15 and triton 3.9). torch imports triton lazily — creating the first
    optimizer imports ``torch._dynamo``, which does — so a run or a benchmark that rasterized with
    moderngl first died there. Loaded in this order, both work.
    """
    from importlib.util import find_spec

    if find_spec("triton") is not None:
        import triton  # noqa: F401

class ModernGLRenderer:
    """Rasterizer on OpenGL 3.3+ through EGL (Mesa llvmpipe on CPU, the GPU where EGL exposes it)."""

    name: ClassVar[str] = "moderngl"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = "headless OpenGL rasterizer (moderngl, EGL): triangle ids and depth"

    @dataclass
    class Config:
        backend: str = "egl"  # moderngl context backend: egl (headless) or another moderngl backend, e.g. x11
        device_index: int = 0  # EGL device (GPU) to use where several exist
        libegl: str = ""  # EGL library to load (e.g. "libEGL_nvidia.so.0"); empty: the system's libEGL

    def __init__(self, config: "ModernGLRenderer.Config | None" = None):
        self.config = config or self.Config()
        self._ctx = None
        self._program = None
        self._targets: dict[tuple[int, int], object] = {}
        self._mesh_key = None
        self._vbo = self._ibo = self._vao = None

    @property
    def gl_renderer(self) -> str:
        """The GL_RENDERER string of the context (creates it if needed), e.g. 'llvmpipe (LLVM 15…)'."""
        return self._context().info["GL_RENDERER"]

    def _context(self):
        if self._ctx is not None:
            return self._ctx
        try:
            import moderngl
        except ImportError as error:
            raise RendererUnavailableError(f"the moderngl renderer needs the moderngl package ({error}); "
                                           f"pip install moderngl, or select renderer.name=torch") from error
        _load_triton_first()
        kwargs = {"backend": self.config.backend}
        if self.config.device_index:
            kwargs["device_index"] = self.config.device_index
        if self.config.libegl:
            kwargs["libegl"] = self.config.libegl
        try:
            ctx = moderngl.create_standalone_context(require=330, **kwargs)
        except Exception as error:  # glcontext raises bare Exceptions for missing libraries
            raise RendererUnavailableError(
                f"could not create a headless OpenGL context through {self.config.backend.upper()} "
                f"({error}); {INSTALL_HINT}") from error
        renderer = ctx.info["GL_RENDERER"]
        if "llvmpipe" in renderer.lower() and torch.cuda.is_available():
            warnings.warn(f"the moderngl renderer runs on {renderer} (CPU) although a CUDA GPU is present: "
                          "NVIDIA's EGL library (libEGL_nvidia.so.0, part of the driver) is not visible; "
                          "install it for GPU rasterization, or use renderer.name=torch", RuntimeWarning,
                          stacklevel=3)
        self._program = ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
        ctx.enable_direct(_GL_DEPTH_CLAMP)
        self._ctx = ctx
        return ctx

    def _target(self, width: int, height: int):
        target = self._targets.get((width, height))
        if target is None:
            ctx = self._ctx
            color = ctx.texture((width, height), 2, dtype="i4")
            depth = ctx.depth_renderbuffer((width, height))
            target = ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            self._targets[(width, height)] = target
        return target

    def _bind_mesh(self, num_vertices: int, triangles: np.ndarray) -> None:
        key = (num_vertices, triangles.shape[0], hash(triangles.tobytes()))
        if key == self._mesh_key:
            return
        ctx = self._ctx
        for resource in (self._vao, self._vbo, self._ibo):
            if resource is not None:
                resource.release()
        self._vbo = ctx.buffer(reserve=num_vertices * 16, dynamic=True)
        self._ibo = ctx.buffer(triangles.astype(np.int32).tobytes())
        self._vao = ctx.vertex_array(self._program, [(self._vbo, "4f", "in_clip")], index_buffer=self._ibo,
                                     index_element_size=4)
        self._mesh_key = key

    def rasterize(self, verts_clip: torch.Tensor, triangles: torch.Tensor, resolution: tuple[int, int],
                  cull_backfaces: bool = False) -> RasterOutput:
        """``verts_clip`` [V, N, 4], ``triangles`` [F, 3] int64, ``resolution`` (H, W) -> RasterOutput.

        The output is on the device of ``verts_clip`` (drawing happens on the GL device).
        """
        import moderngl

        height, width = (int(r) for r in resolution)
        if verts_clip.dim() != 3 or verts_clip.shape[-1] != 4 or triangles.dim() != 2 or triangles.shape[-1] != 3:
            raise InvalidMeshError(f"need verts_clip [V, N, 4] and triangles [F, 3]; got "
                                   f"{tuple(verts_clip.shape)} and {tuple(triangles.shape)}")
        ctx = self._context()
        clip = verts_clip.detach().to("cpu", torch.float32).contiguous().numpy()
        tris = triangles.detach().to("cpu", torch.int64).numpy()
        self._bind_mesh(clip.shape[1], tris)
        target = self._target(width, height)
        target.use()
        ctx.viewport = (0, 0, width, height)
        ctx.enable(moderngl.DEPTH_TEST)
        if cull_backfaces:
            ctx.enable(moderngl.CULL_FACE)
            ctx.front_face, ctx.cull_face = "ccw", "back"
        else:
            ctx.disable(moderngl.CULL_FACE)
        ids = np.empty((clip.shape[0], height, width), dtype=np.int64)
        depth = np.empty((clip.shape[0], height, width), dtype=np.float32)
        for view, view_clip in enumerate(clip):
            ids[view], depth[view] = self._draw_view(target, view_clip, tris)
        return RasterOutput(triangle_id=torch.from_numpy(ids).to(verts_clip.device),
                            depth=torch.from_numpy(depth).to(verts_clip.device))

    def _draw_view(self, target, view_clip: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ctx = self._ctx
        kept = (view_clip[:, 3][tris] > 0).all(axis=1) & np.isfinite(view_clip[tris]).all(axis=(1, 2))
        self._vbo.write(np.ascontiguousarray(view_clip).tobytes())
        target.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if kept.all():
            self._vao.render()
            order = None
        else:  # a per-view index buffer of the kept triangles; gl_PrimitiveID indexes into it
            order = np.nonzero(kept)[0]
            index = ctx.buffer(tris[order].astype(np.int32).tobytes())
            vao = ctx.vertex_array(self._program, [(self._vbo, "4f", "in_clip")], index_buffer=index,
                                   index_element_size=4)
            if order.size:
                vao.render()
            vao.release()
            index.release()
        height, width = target.size[1], target.size[0]
        data = np.frombuffer(target.read(components=2, dtype="i4"), dtype=np.int32).reshape(height, width, 2)[::-1]
        primitive = data[..., 0].astype(np.int64) - 1
        if order is not None and order.size:
            primitive = np.where(primitive >= 0, order[np.clip(primitive, 0, None)], -1)
        depth = np.where(primitive >= 0, data[..., 1].copy().view(np.float32), np.inf)
        return primitive, depth
