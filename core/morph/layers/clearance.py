"""Keep cloth off the skin it covers: push a fitted layer's vertices out of the visible body, differentiably.

MakeHuman's bindings place a garment a few millimetres off the body it was authored on, but MPFB2's
rule deletes only the skin wholly under a garment (:func:`morph.layers.outfit.hidden_polygons`): the
ring of skin at a cuff, collar or hem stays, and on another body shape — or wherever the artist's
fit was tight — that ring lies a millimetre or two *outside* the cloth and shows through it (measured
with ``python -m morph_body.dress_check --clearance 0`` on the quick build, over the shape box and the walk:
in its worst pose 0.16–9.8 % of a suit's covered visible skin pokes through, 10 % of a pair of shoes'; with the
push 12 of the 18 suits and shoes stay at or under 0.5 %, docs/guides/assets.md "Checks"). Neither MPFB2 nor MakeHuman corrects it; cloth
tools do it with a collision offset (Blender's cloth ``distance_min``, Marvelous Designer's
"skin offset"). :class:`SkinClearance` does the static part of that on every evaluation of the
dressed prior's vertices:

    v' = v + max_k  w_k · relu(c − (v − p_k) · n_k) · n_k        (the k of the largest push)

for each layer vertex ``v``, over its ``K`` candidate skin vertices ``p_k`` with area-weighted vertex
normals ``n_k`` (outward: counter-clockwise faces; :func:`morph.render.shading.vertex_normals`) and lateral weights
``w_k = clamp(1 − |lateral_k| / reach, 0, 1)``, where ``lateral_k`` is ``v − p_k`` less its part along
``n_k``: a cloth vertex is lifted to ``c`` (the clearance) above the tangent plane of the skin right
under it, fully where it sits over a skin vertex and not at all ``reach`` to the side (so cloth over
a deleted hole, whose nearest kept skin is the hole's rim, is left alone, and the push fades out
without a step). Cloth already further out than ``c`` does not move.

The candidates — the ``K`` visible skin vertices nearest each layer vertex among those within a few
polygon rings of the body vertices its binding names (:func:`ring_pool`; not merely the nearest skin:
in an A pose a hand hangs beside the hip a skirt covers), within ``2 · reach`` of it — are chosen once,
on the template of the mean shape: a layer is bound to the skin, so the same skin stays under it in
every shape of the box. The choice is fixed; the push is piecewise linear in the body's and the layer's
vertices (gradients reach the coefficients through ``p``, ``n`` and ``v``).
Hand-written because no installable library does a batched, differentiable skin offset in torch;
the nearest-vertex search is brute force in chunks (``torch.cdist``), as
:func:`morph.layers.skin.nearest_body_vertex` does (morph carries no k-d tree library).

Skinned in motion, cloth and skin move by nearly the same weights (:mod:`.skin`), so the rest
clearance mostly holds in a walk; the dress check measures both. What the lift cannot reach — a body in
the far corners of the box growing through the cloth — :mod:`.tuck` does from the other side, after it:
it pushes the covered skin in.

:func:`ring_pool` is kept for both: for the lift it showed no measured benefit at ``K = 16`` over the nearest
visible skin (a review's dress check), but the tuck, which
looks from the skin towards the cloth over it, needs it (without it a hand hanging beside the hip is pushed
in by the skirt: ``tests/layers/test_tuck.py``).
"""

from __future__ import annotations

import numpy as np
import torch

from ..render.shading import vertex_normals

__all__ = ["SkinClearance", "ring_pool"]

#: the default candidate skin vertices per layer vertex
NEIGHBOURS = 16


class SkinClearance(torch.nn.Module):
    """Lift one layer ``clearance_m`` off the visible skin under it (module doc).

    Args:
        layer_rest: [M, 3] the layer's vertices on the mean shape (world).
        body_rest: [N, 3] the body's vertices on the mean shape (world).
        skin_triangles: [F, 3] the visible body triangles (body vertex indices; hidden ones left out).
        clearance_m: ``c``, in the prior's world units (metres for the body prior).
        reach_m: the lateral reach of a skin vertex's push, and the farthest a candidate may be.
        neighbours: ``K``.
        pool: [M, P] the body vertices each layer vertex may take its candidates from (−1 pads;
            :func:`ring_pool`: the skin around the vertices its binding names); None: all the visible skin.

    ``forward(body [B, N, 3], layer [B, M, 3], normals=None) -> [B, M, 3]``. Buffers: ``layer_index`` [M'] (the layer
    vertices with a candidate), ``candidates`` [M', K] (body indices; a missing one repeats the nearest),
    ``triangles`` [F, 3].
    """

    def __init__(self, layer_rest: torch.Tensor, body_rest: torch.Tensor, skin_triangles: torch.Tensor,
                 clearance_m: float, reach_m: float = 0.025, neighbours: int = NEIGHBOURS,
                 pool: torch.Tensor | None = None) -> None:
        super().__init__()
        self.clearance_m, self.reach_m = float(clearance_m), float(reach_m)
        triangles = torch.as_tensor(skin_triangles, dtype=torch.int64).reshape(-1, 3)
        layer_rest, body_rest = torch.as_tensor(layer_rest).double(), torch.as_tensor(body_rest).double()
        visible = torch.zeros(body_rest.shape[0], dtype=torch.bool)
        visible[triangles.reshape(-1)] = True
        if pool is None:  # every visible skin vertex may lie under every layer vertex
            pool = torch.nonzero(visible).flatten().expand(layer_rest.shape[0], -1)
        pool = torch.as_tensor(pool, dtype=torch.int64)
        chosen, distance = _nearest_in_pool(layer_rest, body_rest, pool, visible, int(neighbours))
        # a candidate beyond reach can never push (its lateral weight is 0 wherever it would): drop it for the nearest
        near = distance <= 2 * self.reach_m
        has = near[:, 0]
        chosen = torch.where(near, chosen, chosen[:, :1])
        self.register_buffer("layer_index", torch.nonzero(has).flatten())
        self.register_buffer("candidates", chosen[has])
        self.register_buffer("triangles", triangles)

    def forward(self, body: torch.Tensor, layer: torch.Tensor, normals: torch.Tensor | None = None) -> torch.Tensor:
        """``normals``: [B, N, 3] the body's vertex normals over ``triangles`` when the caller has them (a dressed
        prior computes them once for all its layers), else computed here."""
        if self.clearance_m <= 0 or not self.layer_index.numel():
            return layer
        normals = vertex_normals(body, self.triangles) if normals is None else normals
        points, point_normals = _gather_rows(body, self.candidates), _gather_rows(normals, self.candidates)
        cloth = _gather_rows(layer, self.layer_index)  # [B, M', 3]
        offset = cloth[:, :, None] - points
        height = (offset * point_normals).sum(-1)  # above each candidate's tangent plane
        lateral = (offset - height[..., None] * point_normals).norm(dim=-1)
        weight = (1.0 - lateral / self.reach_m).clamp(0.0, 1.0)
        push = weight * torch.relu(self.clearance_m - height)  # [B, M', K]
        largest = push.argmax(dim=-1, keepdim=True)
        amount = push.gather(-1, largest)  # [B, M', 1]
        direction = point_normals.gather(2, largest[..., None].expand(-1, -1, 1, 3))[:, :, 0]
        lift = (amount * direction).transpose(0, 1).reshape(len(self.layer_index), -1)  # [M', B * 3]
        rows = torch.zeros(layer.shape[1], lift.shape[1], dtype=lift.dtype, device=lift.device)
        return layer + rows.index_add(0, self.layer_index, lift).view(layer.shape[1], layer.shape[0], 3).transpose(0, 1)


def _gather_rows(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``values`` [B, N, 3] at vertex ``index`` (any shape) -> [B, *index.shape, 3], gathered along a leading axis:
    on the CPU an index_add (the gather's backward) along dim 0 of a 2-D tensor is ~10x faster than along dim 1."""
    rows = values.transpose(0, 1).reshape(values.shape[1], -1)  # [N, B * 3]
    picked = rows.index_select(0, index.reshape(-1)).view(*index.shape, values.shape[0], 3)
    return picked.movedim(-2, 0)


def _nearest_in_pool(layer_rest: torch.Tensor, body_rest: torch.Tensor, pool: torch.Tensor, visible: torch.Tensor,
                     k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(index [M, K], distance [M, K]): each layer vertex's ``k`` nearest visible vertices of its ``pool`` row
    ([M, P] body indices, −1 for none); a row with fewer has +inf distances (and index 0) in the rest."""
    k = max(1, min(k, pool.shape[1])) if pool.shape[1] else 1
    chosen = torch.zeros(pool.shape[0], k, dtype=torch.int64)
    distance = torch.full((pool.shape[0], k), float("inf"), dtype=torch.float64)
    if not pool.shape[1]:
        return chosen, distance
    for start in range(0, pool.shape[0], 1024):
        rows = pool[start:start + 1024]
        valid = (rows >= 0) & visible[rows.clamp_min(0)]
        gap = (body_rest[rows.clamp_min(0)] - layer_rest[start:start + 1024, None]).norm(dim=-1)
        best = gap.masked_fill(~valid, float("inf")).topk(k, dim=1, largest=False)
        chosen[start:start + 1024] = rows.gather(1, best.indices).clamp_min(0)
        distance[start:start + 1024] = best.values
    return chosen, distance


def ring_pool(anchors: np.ndarray, polygon_sizes: np.ndarray, polygon_vertices: np.ndarray, num_vertices: int,
              rings: int = 2) -> torch.Tensor:
    """[M, P] int64: for each row of ``anchors`` ([M, A] body vertex indices, e.g. the three a layer vertex is bound
    to), every body vertex within ``rings`` polygon rings of them (two vertices are neighbours when they share a
    polygon), padded with −1. The skin a garment vertex lies over is the skin its binding names and around it,
    not whatever happens to be near (a hand hangs beside the hip a skirt covers)."""
    sizes = np.asarray(polygon_sizes, np.int64)
    corners = np.asarray(polygon_vertices, np.int64)
    width = int(sizes.max(initial=1))
    padded = np.full((len(sizes), width), -1, dtype=np.int64)
    column = np.arange(len(corners)) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    padded[np.repeat(np.arange(len(sizes)), sizes), column] = corners
    first, second = np.broadcast_arrays(padded[:, :, None], padded[:, None, :])
    keep = (first >= 0) & (second >= 0)
    pairs = np.unique(np.stack([first[keep], second[keep]], axis=1), axis=0)  # (v, w) sharing a polygon, v = w too
    degree = np.bincount(pairs[:, 0], minlength=num_vertices)
    neighbours = np.full((num_vertices + 1, max(int(degree.max(initial=1)), 1)), -1, dtype=np.int64)
    slot = np.arange(len(pairs)) - np.repeat(np.cumsum(degree) - degree, degree)
    neighbours[pairs[:, 0], slot] = pairs[:, 1]  # row num_vertices (index −1) stays −1: "none" has no neighbours
    frontier = np.asarray(anchors, np.int64)
    for _ in range(int(rings)):
        frontier = _row_unique(neighbours[frontier].reshape(len(frontier), -1))
    return torch.as_tensor(frontier)


def _row_unique(rows: np.ndarray) -> np.ndarray:
    """Each row's distinct values ≥ 0, left-aligned and padded with −1 to the longest row's count."""
    ordered = np.sort(rows, axis=1)
    repeated = np.zeros_like(ordered, dtype=bool)
    repeated[:, 1:] = ordered[:, 1:] == ordered[:, :-1]
    ordered[repeated | (ordered < 0)] = np.iinfo(np.int64).max
    ordered = np.sort(ordered, axis=1)
    count = int((ordered != np.iinfo(np.int64).max).sum(axis=1).max(initial=0))
    ordered = ordered[:, :max(count, 1)]
    ordered[ordered == np.iinfo(np.int64).max] = -1
    return ordered
