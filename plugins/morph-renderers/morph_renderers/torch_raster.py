"""``torch`` renderer: a vectorised bounding-box rasterizer in pure torch (CPU and CUDA).

Steps: project once; per triangle the integer box of the pixel centres it may
cover (triangles with a corner at w <= 0, zero area, an empty box or — when culling — clockwise
winding are dropped); a small table of edge functions and the 1/w plane per triangle; the
(triangle, box pixel) candidates enumerated with ``repeat_interleave`` in chunks of at most
``max_candidates``; a z-buffer by ``scatter_reduce_(…, "amin")`` on the int64 key
``(float bits of w) << 32 | triangle id``: deterministic, nearer wins, ties go to the lowest id.
A pixel centre on an edge counts as inside both triangles (the z-buffer then picks one). There
is no near/far clipping: a triangle whose corners all have w > 0 is drawn whole, one with any
corner at w <= 0 is dropped (as the ``Renderer`` protocol says).

On the CPU (float32, numba installed) the same rasterizer runs as compiled loops
(:mod:`.rasterize_kernel`, bit-identical, about 10x faster), registered as the op ``rasterize``
of :mod:`morph.kernels`, which chooses between the two; ``kernel="torch"`` forces the
vectorised formulation (the reference), which CUDA always runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from morph import kernels
from morph.config import StrEnum
from morph.errors import ConfigError, InvalidMeshError
from morph.types import RasterOutput

from . import rasterize_kernel

__all__ = ["TorchRenderer", "RasterKernel", "rasterize", "raster_kernel"]

_EMPTY = torch.iinfo(torch.int64).max


class RasterKernel(StrEnum):
    """``renderer.kernel`` (member name = value: omegaconf writes an Enum field by name)."""

    auto = "auto"
    torch = "torch"
    numba = "numba"


KERNELS = tuple(RasterKernel)
#: ``kernel`` as the registry's choice of implementation
_CHOICES = {"auto": "auto", "torch": "reference", "numba": "cpu"}


def raster_kernel(verts_clip: torch.Tensor, kernel: str = "auto") -> str:
    """Which implementation rasterizes ``verts_clip``: "numba" (CPU float32 with numba) or "torch"."""
    if kernel not in KERNELS:
        raise ConfigError(f"renderer.kernel={kernel!r}: use auto, torch or numba")
    fits = verts_clip.device.type == "cpu" and verts_clip.dtype == torch.float32
    if kernel == "numba" and (not kernels.available("cpu") or not fits):
        raise ConfigError(f"renderer.kernel='numba' needs numba and float32 CPU vertices (got "
                          f"{verts_clip.dtype} on {verts_clip.device}); use kernel='auto'")
    # auto stands aside inside morph.kernels.torch_formulations (CUDA's path, on the CPU)
    path = kernels.resolve("rasterize", verts_clip.device, verts_clip.dtype, _CHOICES[kernel])
    return "numba" if path == "cpu" else "torch"


def _triangle_tables(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                     cull_backfaces: bool):
    """Per kept (view, triangle): [M] ids, [M, 9] edge functions and 1/w plane, [M, 3] int box."""
    num_views, num_vertices = verts_clip.shape[:2]
    w = verts_clip[..., 3]
    inv_w = 1.0 / torch.where(w > 0, w, torch.ones_like(w))
    # per vertex first (N < 3F): pixel x, y (y down), 1/w, "in front of the camera"; channels
    # first and corners gathered corner-major, so every [V, F] operand below is contiguous
    per_vertex = torch.stack([(verts_clip[..., 0] * inv_w + 1) * (width / 2) - 0.5,
                              (1 - verts_clip[..., 1] * inv_w) * (height / 2) - 0.5,
                              inv_w, (w > 0).to(verts_clip.dtype)], dim=1)  # [V, 4, N]
    # ([V·4, N] along dim 1: index_select on the last dim of the 3-d tensor is ~10× slower)
    corners = per_vertex.reshape(num_views * 4, -1).index_select(1, triangles.T.reshape(-1))
    corners = corners.reshape(num_views, 4, 3, -1)
    x, y, iw = corners[:, 0], corners[:, 1], corners[:, 2]  # [V, 3, F]
    x0, x1, x2 = x.unbind(1)
    y0, y1, y2 = y.unbind(1)
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)  # pixel y points down: < 0 is CCW in NDC
    valid = (corners[:, 3].amin(1) > 0) & (area != 0) & torch.isfinite(area)
    if cull_backfaces:
        valid &= area < 0
    x_low = torch.ceil(x.amin(1)).clamp(min=0)
    x_high = torch.floor(x.amax(1)).clamp(max=width - 1)
    y_low = torch.ceil(y.amin(1)).clamp(min=0)
    y_high = torch.floor(y.amax(1)).clamp(max=height - 1)
    valid &= (x_low <= x_high) & (y_low <= y_high)
    kept = torch.nonzero(valid.reshape(-1)).squeeze(1)

    def pick(values: torch.Tensor) -> torch.Tensor:  # [V, F] -> [M]: the table is built for kept ones only
        return values.reshape(-1).index_select(0, kept)

    x0, x1, x2, y0, y1, y2, area = (pick(v) for v in (x0, x1, x2, y0, y1, y2, area))
    iw0, iw1, iw2 = (pick(v) for v in iw.unbind(1))
    # barycentric b_i = a_i (x − x2) + c_i (y − y2) for i = 0, 1 (b_2 = 1 − b_0 − b_1)
    table = torch.stack([x2, y2, (y1 - y2) / area, (x2 - x1) / area, (y2 - y0) / area, (x0 - x2) / area,
                         iw0 - iw2, iw1 - iw2, iw2], dim=-1)
    box = torch.stack([pick(x_low), pick(y_low), pick(x_high - x_low + 1), pick(y_high - y_low + 1)], dim=-1).long()
    return kept, table, box


def _rasterize_chunk(zbuffer: torch.Tensor, kept: torch.Tensor, table: torch.Tensor, box: torch.Tensor,
                     num_faces: int, height: int, width: int) -> None:
    count = box[:, 2] * box[:, 3]
    owner = torch.repeat_interleave(torch.arange(kept.numel(), device=kept.device), count)
    first = torch.cumsum(count, 0) - count
    local = torch.arange(owner.numel(), device=kept.device) - first.index_select(0, owner)
    owner_box = box.index_select(0, owner)
    box_width = owner_box[:, 2]
    px = owner_box[:, 0] + local % box_width
    py = owner_box[:, 1] + local // box_width
    row = table.index_select(0, owner)
    dx, dy = px.to(table.dtype) - row[:, 0], py.to(table.dtype) - row[:, 1]
    b0 = row[:, 2] * dx + row[:, 3] * dy
    b1 = row[:, 4] * dx + row[:, 5] * dy
    inside = torch.nonzero((b0 >= 0) & (b1 >= 0) & (b0 + b1 <= 1)).squeeze(1)
    inv_w = row[inside, 8] + b0[inside] * row[inside, 6] + b1[inside] * row[inside, 7]
    depth_bits = (1.0 / inv_w).float().view(torch.int32).long()
    view_face = kept.index_select(0, owner.index_select(0, inside))
    view, face = view_face // num_faces, view_face % num_faces
    key = (depth_bits << 32) | face
    pixel = (view * height + py.index_select(0, inside)) * width + px.index_select(0, inside)
    zbuffer.scatter_reduce_(0, pixel, key, reduce="amin")


def rasterize(verts_clip: torch.Tensor, triangles: torch.Tensor, resolution: tuple[int, int],
              cull_backfaces: bool = False, max_candidates: int = 1 << 22, kernel: str = "auto") -> RasterOutput:
    """Triangle id and view depth per pixel centre (see :class:`TorchRenderer`).

    ``kernel``: "auto" (the numba loops for float32 CPU vertices where numba is installed, else
    the torch formulation), "torch" or "numba" — the same raster either way.
    """
    height, width = (int(r) for r in resolution)
    if verts_clip.dim() != 3 or verts_clip.shape[-1] != 4:
        raise InvalidMeshError(f"verts_clip must be [V, N, 4]; got {tuple(verts_clip.shape)}")
    if triangles.dim() != 2 or triangles.shape[-1] != 3:
        raise InvalidMeshError(f"triangles must be [F, 3]; got {tuple(triangles.shape)}")
    with torch.no_grad():
        verts_clip = verts_clip.detach()
        triangles = triangles.to(device=verts_clip.device, dtype=torch.int64)
        raster_kernel(verts_clip, kernel)  # an unknown kernel, or numba where it cannot run, raises
        return kernels.dispatch("rasterize", verts_clip, triangles, height, width, cull_backfaces, max_candidates,
                                choice=_CHOICES[kernel])


def _rasterize_cpu(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                   cull_backfaces: bool, max_candidates: int) -> RasterOutput:
    """The compiled loops (:mod:`.rasterize_kernel`; ``max_candidates`` bounds the torch formulation only)."""
    triangle_id, depth = rasterize_kernel.rasterize_views(verts_clip, triangles, height, width, cull_backfaces,
                                                          torch.get_num_threads())
    return RasterOutput(triangle_id=triangle_id, depth=depth)


def _rasterize_reference(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                         cull_backfaces: bool, max_candidates: int) -> RasterOutput:
    """The vectorised torch formulation (CPU or CUDA)."""
    zbuffer = _rasterize_torch(verts_clip, triangles, height, width, cull_backfaces, max_candidates)
    empty = zbuffer == _EMPTY
    triangle_id = torch.where(empty, -1, zbuffer & 0xFFFFFFFF)
    depth = (zbuffer >> 32).int().view(torch.float32)
    depth = torch.where(empty, torch.inf, depth)
    shape = (verts_clip.shape[0], height, width)
    return RasterOutput(triangle_id=triangle_id.reshape(shape), depth=depth.reshape(shape))


def _rasterize_torch(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                     cull_backfaces: bool, max_candidates: int) -> torch.Tensor:
    """[V·H·W] int64 z-buffer keys by the vectorised formulation (CPU or CUDA)."""
    zbuffer = torch.full((verts_clip.shape[0] * height * width,), _EMPTY, dtype=torch.int64,
                         device=verts_clip.device)
    kept, table, box = _triangle_tables(verts_clip, triangles, height, width, cull_backfaces)
    ends = torch.cumsum(box[:, 2] * box[:, 3], 0)
    start = 0
    while start < kept.numel():
        # the next chunk ends where the running candidate count passes the budget
        limit = (int(ends[start - 1]) if start else 0) + max_candidates
        limit = torch.tensor(limit, device=ends.device)
        stop = max(start + 1, int(torch.searchsorted(ends, limit, right=True)))
        part = slice(start, stop)
        _rasterize_chunk(zbuffer, kept[part], table[part], box[part], triangles.shape[0], height, width)
        start = stop
    return zbuffer


def _case() -> kernels.KernelCase:
    """The equivalence test's inputs: a sphere seen by two cameras, one corner behind one of them."""
    generator = torch.Generator().manual_seed(0)
    from morph.render.meshes import icosphere

    verts, triangles = icosphere(2)
    verts = torch.as_tensor(verts, dtype=torch.float32)
    clip = torch.stack([torch.cat([verts * scale + shift, torch.ones(len(verts), 1)], dim=1)
                        for scale, shift in ((0.6, 0.0), (0.9, 0.05))])
    clip[..., 3] += 2.0 + 0.1 * torch.rand(clip.shape[:2], generator=generator)
    clip[1, 0, 3] = -1.0  # a corner behind the camera: its triangles are dropped
    return kernels.KernelCase(args=(clip, torch.as_tensor(triangles, dtype=torch.int64), 48, 40, True, 1 << 22),
                              rtol=0.0, atol=0.0, thread_identical=True, outputs=lambda r: (r.triangle_id, r.depth))


kernels.register(kernels.Kernel(
    "rasterize", reference=_rasterize_reference, cpu=_rasterize_cpu, dtypes=(torch.float32,), case=_case,
    modules=("morph_renderers.rasterize_kernel",),
    # it compacts the triangles in view and the candidate (triangle, pixel) pairs, in chunks whose
    # number depends on the mesh and the resolution (two ``int`` reads per extra chunk)
    sync_places=frozenset({"_triangle_tables nonzero", "_rasterize_chunk repeat_interleave",
                           "_rasterize_chunk nonzero", "_rasterize_torch __int__"})))


class TorchRenderer:
    """Pure-torch rasterizer: runs wherever the vertices are (CPU or CUDA), deterministic."""

    name: ClassVar[str] = "torch"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = "vectorised bounding-box rasterizer in pure torch (CPU and CUDA)"

    @dataclass
    class Config:
        max_candidates: int = 1 << 22  # (triangle, pixel) candidates per chunk of the torch kernel: bounds memory
        kernel: RasterKernel = RasterKernel.auto  # auto: compiled numba loops for CPU tensors (bit-identical), torch ops elsewhere; torch; numba

    def __init__(self, config: "TorchRenderer.Config | None" = None):
        self.config = config or self.Config()
        if self.config.kernel not in KERNELS:
            raise ConfigError(f"renderer.kernel={self.config.kernel!r}: use auto, torch or numba")

    def rasterize(self, verts_clip: torch.Tensor, triangles: torch.Tensor, resolution: tuple[int, int],
                  cull_backfaces: bool = False) -> RasterOutput:
        """``verts_clip`` [V, N, 4], ``triangles`` [F, 3] int64, ``resolution`` (H, W) -> RasterOutput."""
        return rasterize(verts_clip, triangles, resolution, cull_backfaces, self.config.max_candidates,
                         self.config.kernel)
