"""``torch`` renderer: a vectorised bounding-box rasterizer in pure torch (CPU and CUDA).

Steps (RENDERING.md): project once; per triangle the integer box of the pixel centres it may
cover (triangles with a corner at w <= 0, zero area, an empty box or — when culling — clockwise
winding are dropped); a small table of edge functions and the 1/w plane per triangle; the
(triangle, box pixel) candidates enumerated with ``repeat_interleave`` in chunks of at most
``max_candidates``; a z-buffer by ``scatter_reduce_(…, "amin")`` on the int64 key
``(float bits of w) << 32 | triangle id``: deterministic, nearer wins, ties go to the lowest id.
A pixel centre on an edge counts as inside both triangles (the z-buffer then picks one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch

from morph.errors import InvalidMeshError
from morph.types import RasterOutput

__all__ = ["TorchRenderer", "rasterize"]

_EMPTY = torch.iinfo(torch.int64).max


def _triangle_tables(verts_clip: torch.Tensor, triangles: torch.Tensor, height: int, width: int,
                     cull_backfaces: bool):
    """Per kept (view, triangle): box, edge-function coefficients and 1/w plane, in pixel units."""
    corners = verts_clip[:, triangles]  # [V, F, 3, 4]
    w = corners[..., 3]
    valid = (w > 0).all(dim=-1)
    inv_w = 1.0 / torch.where(w > 0, w, torch.ones_like(w))
    x = (corners[..., 0] * inv_w + 1) * (width / 2) - 0.5
    y = (1 - corners[..., 1] * inv_w) * (height / 2) - 0.5
    x0, x1, x2 = x.unbind(-1)
    y0, y1, y2 = y.unbind(-1)
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)  # pixel y points down: < 0 is CCW in NDC
    valid &= (area != 0) & torch.isfinite(area)
    if cull_backfaces:
        valid &= area < 0
    x_low = torch.ceil(x.amin(-1)).clamp(min=0)
    x_high = torch.floor(x.amax(-1)).clamp(max=width - 1)
    y_low = torch.ceil(y.amin(-1)).clamp(min=0)
    y_high = torch.floor(y.amax(-1)).clamp(max=height - 1)
    valid &= (x_low <= x_high) & (y_low <= y_high)
    view, face = torch.nonzero(valid, as_tuple=True)
    pick = lambda t: t[view, face]  # noqa: E731 - a local shorthand for the gathers below
    x0, x1, x2, y0, y1, y2, area = map(pick, (x0, x1, x2, y0, y1, y2, area))
    # barycentric b_i = a_i (x − x2) + c_i (y − y2) for i = 0, 1 (b_2 = 1 − b_0 − b_1)
    a0, c0 = (y1 - y2) / area, (x2 - x1) / area
    a1, c1 = (y2 - y0) / area, (x0 - x2) / area
    iw0, iw1, iw2 = inv_w[view, face].unbind(-1)
    table = torch.stack([x2, y2, a0, c0, a1, c1, iw0 - iw2, iw1 - iw2, iw2], dim=1)
    box = torch.stack([pick(x_low), pick(y_low), pick(x_high), pick(y_high)], dim=1).long()
    return view, face, table, box


def _rasterize_chunk(zbuffer: torch.Tensor, view: torch.Tensor, face: torch.Tensor, table: torch.Tensor,
                     box: torch.Tensor, height: int, width: int) -> None:
    box_width = box[:, 2] - box[:, 0] + 1
    count = box_width * (box[:, 3] - box[:, 1] + 1)
    owner = torch.repeat_interleave(torch.arange(face.numel(), device=face.device), count)
    first = torch.cumsum(count, 0) - count
    local = torch.arange(owner.numel(), device=face.device) - first[owner]
    bw = box_width[owner]
    px = box[owner, 0] + local % bw
    py = box[owner, 1] + local // bw
    row = table[owner]
    dx, dy = px.to(table.dtype) - row[:, 0], py.to(table.dtype) - row[:, 1]
    b0 = row[:, 2] * dx + row[:, 3] * dy
    b1 = row[:, 4] * dx + row[:, 5] * dy
    inside = (b0 >= 0) & (b1 >= 0) & (b0 + b1 <= 1)
    inv_w = row[:, 8] + b0 * row[:, 6] + b1 * row[:, 7]
    keep = torch.nonzero(inside).squeeze(1)
    depth_bits = (1.0 / inv_w[keep]).float().view(torch.int32).long()
    key = (depth_bits << 32) | face[owner[keep]]
    pixel = (view[owner[keep]] * height + py[keep]) * width + px[keep]
    zbuffer.scatter_reduce_(0, pixel, key, reduce="amin")


def rasterize(verts_clip: torch.Tensor, triangles: torch.Tensor, resolution: tuple[int, int],
              cull_backfaces: bool = False, max_candidates: int = 1 << 22) -> RasterOutput:
    """Triangle id and view depth per pixel centre (see :class:`TorchRenderer`)."""
    height, width = (int(r) for r in resolution)
    if verts_clip.dim() != 3 or verts_clip.shape[-1] != 4:
        raise InvalidMeshError(f"verts_clip must be [V, N, 4]; got {tuple(verts_clip.shape)}")
    if triangles.dim() != 2 or triangles.shape[-1] != 3:
        raise InvalidMeshError(f"triangles must be [F, 3]; got {tuple(triangles.shape)}")
    with torch.no_grad():
        verts_clip = verts_clip.detach()
        triangles = triangles.to(device=verts_clip.device, dtype=torch.int64)
        num_views = verts_clip.shape[0]
        zbuffer = torch.full((num_views * height * width,), _EMPTY, dtype=torch.int64, device=verts_clip.device)
        view, face, table, box = _triangle_tables(verts_clip, triangles, height, width, cull_backfaces)
        count = (box[:, 2] - box[:, 0] + 1) * (box[:, 3] - box[:, 1] + 1)
        ends = torch.cumsum(count, 0)
        start = 0
        while start < face.numel():
            # the next chunk ends where the running candidate count passes the budget
            limit = (int(ends[start - 1]) if start else 0) + max_candidates
            stop = max(start + 1, int(torch.searchsorted(ends, torch.tensor(limit, device=ends.device), right=True)))
            part = slice(start, stop)
            _rasterize_chunk(zbuffer, view[part], face[part], table[part], box[part], height, width)
            start = stop
        empty = zbuffer == _EMPTY
        triangle_id = torch.where(empty, -1, zbuffer & 0xFFFFFFFF)
        depth = (zbuffer >> 32).int().view(torch.float32)
        depth = torch.where(empty, torch.inf, depth)
    shape = (num_views, height, width)
    return RasterOutput(triangle_id=triangle_id.reshape(shape), depth=depth.reshape(shape))


class TorchRenderer:
    """Pure-torch rasterizer: runs wherever the vertices are (CPU or CUDA), deterministic."""

    name: ClassVar[str] = "torch"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = "vectorised bounding-box rasterizer in pure torch (CPU and CUDA)"

    @dataclass
    class Config:
        max_candidates: int = 1 << 22  # (triangle, pixel) candidates per chunk: bounds memory

    def __init__(self, config: "TorchRenderer.Config | None" = None):
        self.config = config or self.Config()

    def rasterize(self, verts_clip: torch.Tensor, triangles: torch.Tensor, resolution: tuple[int, int],
                  cull_backfaces: bool = False) -> RasterOutput:
        """``verts_clip`` [V, N, 4], ``triangles`` [F, 3] int64, ``resolution`` (H, W) -> RasterOutput."""
        return rasterize(verts_clip, triangles, resolution, cull_backfaces, self.config.max_candidates)
