"""Keep the visible skin under the cloth that covers it ("tuck"): push covered skin inward, differentiably.

The lift (:mod:`.clearance`) moves cloth off the skin, but a binding's three vertices cannot follow a
body in the far corners of the prior's box that grows a feature 1–3 cm outside the cloth (the crotch of
a suit's trousers, a wrist past a cuff), and pushing cloth out along strongly curved skin folds it. Game
pipelines do the converse where the skin is covered anyway: Reallusion's "hide inner mesh" / conform and
Daz's collision smoothing move the *body* under the garment. The skin there is hidden by the cloth, so
denting it costs nothing visible, and it cannot fold the cloth. :class:`SkinTuck` does that after the lift,
on every evaluation of the dressed prior's vertices:

    p' = p − max_k  w_k · g(h_k + c) · m_k        (the k of the largest push)

for each visible body vertex ``p``, over its ``K`` candidate layer vertices ``q_k`` with the layer's own
area-weighted vertex normals ``m_k`` (:func:`morph.render.shading.vertex_normals` over the layer's triangles),
each oriented once, on the mean shape, to agree with the skin's outward normal there (MakeHuman's cloth is
mostly counter-clockwise = outward, but a lining or a folded cuff may face the other way; the sign is kept per
pair, so a doubled sheet needs no care beyond it). ``h_k = (p − q_k) · m_k`` is the skin's height above
the cloth's tangent plane at ``q_k``; the skin is pushed along the cloth's inward normal until it lies ``c``
below that plane. ``g`` caps the push: ``g(d) = d`` up to ``cap`` and then fades linearly to 0 at
``1.5 · cap`` (skin that far out along the cloth's normal is outside the garment, not under it, and is never
pulled in; the fade keeps ``p'`` continuous and monotone in ``h``). The lateral weight
``w_k = clamp((reach_k − lateral_k) / (reach_k − inner_k), 0, 1)`` (``lateral_k``: ``p − q_k`` less its part
along ``m_k``) is 1 within ``inner_k`` of a cloth vertex — the larger of :data:`TUCK_INNER_M` and the mean
length of the cloth's edges at ``q_k``, since skin under a garment's interior has a cloth vertex about that
close (a low-poly top has 4–5 cm triangles) — and fades to 0 over the next :data:`TUCK_REACH_M` −
:data:`TUCK_INNER_M` (or that edge length), so the push stays continuous where the skin slides along the cloth
in another shape. It is further multiplied by ``clamp((m_k · n − 0.7) / 0.2, 0, 1)`` with the skin's normal ``n``
in the shape evaluated: a plane from a quarter way round a sleeve would drag the skin sideways, and cloth whose
normal has turned away from the skin (folded over in a far corner of the box) says nothing about it.

The candidates are chosen once, on the mean shape, as the lift's are (the layer is bound to the skin, so
the same cloth stays over it in every shape of the box): for each visible skin vertex, the ``K`` layer
vertices nearest it among those whose bindings name body vertices within a few polygon rings of it (the
inverse of :func:`.clearance.ring_pool`'s table, :data:`morph.layers.outfit.TUCK_RINGS`; not merely the
nearest cloth: in an A pose a hand hangs beside the hip a skirt covers), within :data:`CANDIDATE_M` of it
(loose cloth hangs centimetres off the mean body), whose normal lies within 60° of the skin's (a cuff's rim
faces along the arm: its tangent plane says nothing about the skin inside the cuff). And a skin vertex is
tucked at all only when it is *under* the cloth on the mean shape: the line through it along its nearest
candidate's normal crosses one of its candidates' triangles within :data:`COVERED_M` either way, or passes
less than half a triangle past its edge (:data:`COVERED_SLACK`). Skin past a hem or a cuff, and skin in an
opening (a neckline), is therefore never moved; the lateral fade only keeps the push continuous where a
covered vertex slides towards the edge of its cloth in another shape. The push is piecewise linear in the
body's and the layer's vertices (gradients reach the coefficients through ``p``, ``q``, ``m`` and ``n``).
Hand-written for the reason :mod:`.clearance` gives (no library does a batched,
differentiable skin offset in torch).
"""

from __future__ import annotations

import numpy as np
import torch

from ..render.shading import vertex_normals
from .clearance import NEIGHBOURS, _gather_rows

__all__ = ["SkinTuck", "TUCK_CAP_M", "TUCK_INNER_M", "TUCK_REACH_M"]

#: the farthest a skin vertex is pushed in: the far box's features stand 1–3 cm outside the cloth
#: (docs/guides/assets.md, "Checks"); skin further out than 1.5x this along the cloth's normal is not moved
TUCK_CAP_M = 0.03
#: lateral distance from a cloth vertex within which the skin is pushed fully, at least (MakeHuman's cloth edges are
#: 1–2 cm, so skin under a garment's interior has a cloth vertex about this close; longer edges widen it)
TUCK_INNER_M = 0.01
#: lateral distance at which the push has faded out where the edges are short
TUCK_REACH_M = 0.02
#: the farthest a candidate layer vertex may be from its skin vertex on the mean shape: loose cloth (a shirt over
#: the belly) hangs centimetres off the mean body, and a body in the far box grows through it
CANDIDATE_M = 0.06
#: a skin vertex is tucked only when, on the mean shape, its line along the cloth's normal crosses the cloth within
#: this either way...
COVERED_M = 0.06
#: ... or passes this far past a triangle's edge (barycentric: half a triangle, 5–10 mm on MakeHuman's cloth): the
#: skin right at a hem, which a body elsewhere in the box grows under the cloth
COVERED_SLACK = 0.5
#: a candidate pushes fully where its cloth normal is within ~26° of the skin's in the shape evaluated (cosine), and
#: not at all beyond ~45°: a plane from a quarter way round a sleeve would drag the skin sideways
FACING_FULL, FACING_ZERO = 0.9, 0.7
#: a candidate's cloth normal must lie within this angle's cosine of the skin's normal (60°)
ALIGNED = 0.5


def _mean_edge(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[M] the mean length of the triangle edges at each vertex (0 for a vertex of no triangle)."""
    total, count = np.zeros(len(vertices)), np.zeros(len(vertices))
    for a, b in ((0, 1), (1, 2), (2, 0)):
        length = np.linalg.norm(vertices[faces[:, a]] - vertices[faces[:, b]], axis=1)
        for end in (a, b):
            np.add.at(total, faces[:, end], length)
            np.add.at(count, faces[:, end], 1)
    return total / np.maximum(count, 1)


def _covered(points: np.ndarray, normals: np.ndarray, layer: np.ndarray, faces: np.ndarray,
             chosen: np.ndarray) -> np.ndarray:
    """[S] bool: whether each skin vertex's line ``points + t · normals`` ([S, 3] each: along the cloth's normal)
    crosses, within
    :data:`COVERED_M` either way, a layer triangle (``faces`` [G, 3] into ``layer`` [M, 3]) at one of its candidate
    layer vertices (``chosen`` [S, K]) — the skin under the cloth, not the skin past a hem (Möller–Trumbore, as
    ``morph_body.dress_check`` tests coverage)."""
    if not len(faces):
        return np.zeros(len(points), dtype=bool)
    corner_of = faces.reshape(-1)
    order = np.argsort(corner_of, kind="stable")
    vertex, first, count = np.unique(corner_of[order], return_index=True, return_counts=True)
    incident = np.full((layer.shape[0], int(count.max())), -1, dtype=np.int64)  # each layer vertex's triangles
    rank = np.arange(len(order)) - np.repeat(first, count)
    incident[corner_of[order], rank] = order // 3
    triangles = incident[chosen].reshape(len(points), -1)  # a repeated candidate repeats tests, harmlessly
    which = np.repeat(np.arange(len(points)), triangles.shape[1])
    triangle = triangles.reshape(-1)
    keep = triangle >= 0
    which, triangle = which[keep], triangle[keep]
    corners = layer[faces[triangle]]
    origin, direction = points[which], normals[which]
    edge1, edge2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    p = np.cross(direction, edge2)
    det = np.einsum("ij,ij->i", edge1, p)
    ok = np.abs(det) > 1e-15
    inverse = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    offset = origin - corners[:, 0]
    u = np.einsum("ij,ij->i", offset, p) * inverse
    q = np.cross(offset, edge1)
    v = np.einsum("ij,ij->i", direction, q) * inverse
    t = np.einsum("ij,ij->i", edge2, q) * inverse
    slack = COVERED_SLACK
    hit = ok & (u >= -slack) & (v >= -slack) & (u + v <= 1 + slack) & (np.abs(t) <= COVERED_M)
    covered = np.zeros(len(points), dtype=bool)
    np.logical_or.at(covered, which, hit)
    return covered


class SkinTuck(torch.nn.Module):
    """Push the visible skin under one layer ``depth_m`` below it (module doc).

    Args:
        layer_rest: [M, 3] the layer's vertices on the mean shape (world).
        body_rest: [N, 3] the body's vertices on the mean shape (world).
        skin_triangles: [F, 3] the visible body triangles (body vertex indices; hidden ones left out).
        layer_triangles: [G, 3] the layer's triangles (layer vertex indices, from 0).
        pool: [M, P] the body vertices each layer vertex lies over (−1 pads; :func:`.clearance.ring_pool`);
            None: every visible skin vertex for every layer vertex (tests; a body may then be pushed by cloth
            that only passes near it).
        depth_m: ``c``, how far below the cloth's tangent plane the skin is put (world units); a float, or [M] per
            layer vertex (one module for several layers concatenated, each with its own clearance).
        cap_m, inner_m, reach_m: the push's cap and its lateral plateau and reach (module doc).
        neighbours: ``K``.

    ``forward(body [B, N, 3], layer [B, M, 3], body_normals=None) -> [B, N, 3]``. Buffers: ``skin_index`` [S] (the
    skin vertices under the layer with a candidate), ``candidates`` [S, K] (layer indices; a missing one repeats the
    nearest), ``orientation`` [S, K] (±1: the sign that turns the layer's normal outward there), ``depth``, ``inner``,
    ``reach`` [S, K] (each candidate's ``c`` and lateral plateau and reach),
    ``layer_triangles`` [G, 3], ``triangles`` [F, 3] (the visible skin's).
    """

    def __init__(self, layer_rest: torch.Tensor, body_rest: torch.Tensor, skin_triangles: torch.Tensor,
                 layer_triangles: torch.Tensor, pool: torch.Tensor | None, depth_m: float | torch.Tensor,
                 cap_m: float = TUCK_CAP_M, inner_m: float = TUCK_INNER_M, reach_m: float = TUCK_REACH_M,
                 neighbours: int = NEIGHBOURS) -> None:
        super().__init__()
        depth = np.broadcast_to(np.asarray(torch.as_tensor(depth_m, dtype=torch.float64)), (len(layer_rest),))
        self.depth_m, self.cap_m = float(depth.max(initial=0.0)), float(cap_m)
        self.inner_m, self.reach_m = float(inner_m), float(reach_m)
        if not 0 <= self.inner_m < self.reach_m:
            raise ValueError(f"SkinTuck: inner_m={inner_m} must lie in [0, reach_m={reach_m})")
        skin = torch.as_tensor(skin_triangles, dtype=torch.int64).reshape(-1, 3)
        faces = torch.as_tensor(layer_triangles, dtype=torch.int64).reshape(-1, 3)
        layer_rest, body_rest = torch.as_tensor(layer_rest).double(), torch.as_tensor(body_rest).double()
        visible = np.zeros(body_rest.shape[0], dtype=bool)
        visible[skin.reshape(-1).numpy()] = True
        if pool is None:
            pool = torch.as_tensor(np.flatnonzero(visible)).expand(layer_rest.shape[0], -1)
        pool = np.asarray(torch.as_tensor(pool, dtype=torch.int64))
        layer_of = np.repeat(np.arange(pool.shape[0]), pool.shape[1])
        body_of = pool.reshape(-1)
        keep = body_of >= 0
        layer_of, body_of = layer_of[keep], body_of[keep]
        keep = visible[body_of]
        layer_of, body_of = layer_of[keep], body_of[keep]
        gap = (body_rest[body_of] - layer_rest[layer_of]).norm(dim=1).numpy()
        skin_normals = vertex_normals(body_rest, skin).numpy()
        cloth_normals = vertex_normals(layer_rest, faces).numpy() if faces.numel() else np.zeros_like(layer_rest)
        alignment = np.einsum("ij,ij->i", skin_normals[body_of], cloth_normals[layer_of])
        keep = (gap <= CANDIDATE_M) & (np.abs(alignment) >= ALIGNED)
        layer_of, body_of, gap, alignment = layer_of[keep], body_of[keep], gap[keep], alignment[keep]
        order = np.lexsort((gap, body_of))  # by skin vertex, nearest cloth first
        layer_of, body_of, alignment = layer_of[order], body_of[order], alignment[order]
        skin_index, first, count = np.unique(body_of, return_index=True, return_counts=True)
        k = max(1, min(int(neighbours), int(count.max(initial=1))))
        rank = np.arange(len(body_of)) - np.repeat(first, count)
        row = np.repeat(np.arange(len(skin_index)), count)
        taken = rank < k
        chosen = np.repeat(layer_of[first][:, None], k, axis=1)  # a missing candidate repeats the nearest
        sign = np.repeat(np.sign(alignment[first])[:, None], k, axis=1)
        chosen[row[taken], rank[taken]] = layer_of[taken]
        sign[row[taken], rank[taken]] = np.sign(alignment[taken])
        # under the cloth: along the nearest candidate's normal (the way the skin is pushed), not the skin's own (in a
        # crease, such as the navel, the skin's normal runs along the body and misses the cloth over it)
        covered = _covered(body_rest.numpy()[skin_index], cloth_normals[chosen[:, 0]] * sign[:, :1], layer_rest.numpy(),
                           faces.numpy(), chosen) if len(skin_index) else np.zeros(0, dtype=bool)
        self.register_buffer("skin_index", torch.as_tensor(skin_index[covered], dtype=torch.int64))
        self.register_buffer("candidates", torch.as_tensor(chosen[covered], dtype=torch.int64).reshape(-1, k))
        self.register_buffer("orientation", torch.as_tensor(sign[covered], dtype=torch.float32).reshape(-1, k))
        # the lateral plateau and reach scale with the cloth's own edges there: a low-poly top has 4-5 cm triangles,
        # and skin under its middle is that far from every vertex of it
        edge = _mean_edge(layer_rest.numpy(), faces.numpy())[self.candidates.numpy()]
        inner = np.maximum(self.inner_m, edge)
        self.register_buffer("inner", torch.as_tensor(inner, dtype=torch.float32))
        self.register_buffer("reach", torch.as_tensor(inner + np.maximum(self.reach_m - self.inner_m, edge),
                                                      dtype=torch.float32))
        self.register_buffer("depth", torch.as_tensor(depth[self.candidates.numpy()], dtype=torch.float32))
        self.register_buffer("layer_triangles", faces)
        self.register_buffer("triangles", skin)

    def forward(self, body: torch.Tensor, layer: torch.Tensor,
                body_normals: torch.Tensor | None = None) -> torch.Tensor:
        """``body_normals``: [B, N, 3] the body's vertex normals over ``triangles`` when the caller has them (a dressed
        prior computes them once for its lifts), else computed here."""
        if self.depth_m <= 0 or not self.skin_index.numel():
            return body
        body_normals = vertex_normals(body, self.triangles) if body_normals is None else body_normals
        normals = vertex_normals(layer, self.layer_triangles)  # [B, M, 3]
        cloth = _gather_rows(layer, self.candidates)  # [B, S, K, 3]
        cloth_normals = _gather_rows(normals, self.candidates) * self.orientation.to(layer.dtype)[None, ..., None]
        skin = _gather_rows(body, self.skin_index)  # [B, S, 3]
        offset = skin[:, :, None] - cloth
        height = (offset * cloth_normals).sum(-1)  # above each candidate's tangent plane
        lateral = (offset - height[..., None] * cloth_normals).norm(dim=-1)
        inner, reach = self.inner.to(lateral.dtype), self.reach.to(lateral.dtype)
        weight = ((reach - lateral) / (reach - inner)).clamp(0.0, 1.0)
        # cloth turned away from the skin in this shape (a fold in the far box) says nothing about the skin under it
        facing = (cloth_normals * _gather_rows(body_normals, self.skin_index)[:, :, None]).sum(-1)
        weight = weight * ((facing - FACING_ZERO) / (FACING_FULL - FACING_ZERO)).clamp(0.0, 1.0)
        needed = torch.relu(height + self.depth.to(height.dtype))
        fade = ((1.5 * self.cap_m - needed) / (0.5 * self.cap_m)).clamp(0.0, 1.0)
        push = weight * needed * fade  # [B, S, K]
        largest = push.argmax(dim=-1, keepdim=True)
        amount = push.gather(-1, largest)  # [B, S, 1]
        direction = cloth_normals.gather(2, largest[..., None].expand(-1, -1, 1, 3))[:, :, 0]
        dent = (-amount * direction).transpose(0, 1).reshape(len(self.skin_index), -1)  # [S, B * 3]
        rows = torch.zeros(body.shape[1], dent.shape[1], dtype=dent.dtype, device=dent.device)
        return body + rows.index_add(0, self.skin_index, dent).view(body.shape[1], body.shape[0], 3).transpose(0, 1)
