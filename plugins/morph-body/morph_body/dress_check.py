"""Do the suits and shoes cover the body they are fitted to? Poke-through over the shape box and the walk cycle.

Run: ``python -m morph_body.dress_check [--json] [--shapes 50] [--assets NAME ...] [--frames N] [--full]
[--clearance C] [--no-tuck] [--sheet PNG]``
(reads ``$MORPH_MAKEHUMAN_ASSETS`` or the fetch cache). Issue #30's target: at most 0.5 % per asset.

What is measured, for each suit and each pair of shoes of the ``makehuman`` catalogue, worn alone by
the body prior on the ``game_engine`` rig (:func:`morph.layers.dressing`):

* poses: ``--shapes`` coefficient vectors in the prior's box at rest (seeded, :data:`SEED`): the two
  height extremes first (the box's two ends along the component that changes the height —
  max z − min z of the mesh — most, every other coefficient 0), then uniform samples in the box;
  and every frame of MPFB2's walk cycle (``anny/data/mpfb2/walkcycles/crappy_experimental_female.json``,
  :func:`morph.animation.mpfb.read_walk_cycle`) on the mean shape, posed with morph's own skinning
  (:func:`morph.animation.asset.posed_vertices`: the body and the layer by their merged skin weights).
* visible body vertices: corners of the body polygons the layer keeps (MPFB2's delete rule,
  :func:`morph.layers.outfit.hidden_polygons`); the vertices under a hidden polygon are not drawn.
* each visible skin vertex ``p`` near the layer, with its outward area-weighted normal ``n``
  (:func:`vertex_normals`, counter-clockwise faces), is a line ``p + t · n``; it is met by every layer
  triangle it crosses within ``|t| <= ``:data:`COVERAGE_M` (3 cm), exactly (:func:`ray_triangle`).
* covered: some sheet of the layer crosses that line. A sheet at ``t >= 0`` lies over the skin; one at
  ``t < 0`` lies under it. The vertex **pokes through** when the layer lies only under it — the skin is
  outside every sheet of the cloth there, which is the signed distance below zero the issue names, for a
  surface that is open and may be doubled (a lining under the outer sheet, a folded cuff). Skin past a cuff
  or hem is met by no sheet (its normal line runs beside the cloth), so it is not covered; skin touching
  the cloth counts as under it.
* the share: poking / covered, per pose; the table gives its max over all poses and its mean, and
  the worst pose.

Cost: each candidate vertex (:func:`candidates`, ~1,000 of ~13,000) is paired once, on the mean
shape, with the layer triangles that have a corner within :data:`PAIR_REACH_M` of it
(:func:`ray_pairs`, ~100 each); a pose then costs one vectorised Möller–Trumbore test over those
pairs (a few ms), where trimesh's exact closest-point query takes ~1 s per pose.
(Until the layers were lifted off the skin, :mod:`morph.layers.clearance`, this check used the tangent
plane at the nearest layer vertex; that misread skin past a thick cuff as poking through the cuff's end.)

The body prior is the quick build (:data:`morph_body.testing.SMALL`: 16 shapes, 8 components) unless
``--full`` (the default prior: 500 shapes, 100 components; its first build takes minutes).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .dress_poses import SEED, box_shapes, walk_cycle_path

__all__ = ["COVERAGE_M", "PAIR_REACH_M", "TARGET_SHARE", "SEED", "PokeRow", "walk_cycle_path", "box_shapes",
           "poke_share", "ray_triangle", "ray_pairs", "candidates", "vertex_normals", "nearest_vertex",
           "check_layers", "suits_and_shoes", "format_table", "main"]

#: how far along its normal a skin vertex looks for the cloth over (or under) it
COVERAGE_M = 0.03
#: a triangle is paired with a skin vertex when a corner is this close on the mean shape: a line of length
#: COVERAGE_M meets only triangles whose corners are within COVERAGE_M + a triangle's size (MakeHuman's clothes:
#: edges of 1-2 cm), with room for the box's shapes
PAIR_REACH_M = 0.06
#: issue #30's bound on the poking share of an asset's covered, visible skin
TARGET_SHARE = 0.005


@dataclass(frozen=True)
class PokeRow:
    """One asset's result over every pose: poking share of its covered visible skin (max, mean, worst pose)."""

    kind: str
    name: str
    poses: int
    covered_mean: float
    max_share: float
    mean_share: float
    worst_pose: str
    max_share_shapes: float
    max_share_walk: float


def poke_share(body: np.ndarray, layer: np.ndarray, layer_faces: np.ndarray, body_faces: np.ndarray,
               candidates: np.ndarray, pairs: tuple[np.ndarray, np.ndarray]) -> tuple[float, int]:
    """(share of the covered skin that pokes, number covered) in one pose (module doc).

    body [N, 3], layer [M, 3] world; layer_faces [F, 3] into ``layer``, body_faces [G, 3] into ``body``
    (the kept body triangles); candidates [C]: the visible body vertices that may be covered
    (:func:`candidates`); pairs: (candidate position [Q], layer triangle [Q]) to cast against
    (:func:`ray_pairs`)."""
    skin_normals = vertex_normals(body, body_faces)[candidates]
    which, triangle = pairs
    t = ray_triangle(body[candidates][which], skin_normals[which], layer[layer_faces[triangle]])
    hit = np.abs(t) <= COVERAGE_M  # a miss is nan: False
    front = np.zeros(len(candidates), dtype=bool)
    back = np.zeros(len(candidates), dtype=bool)
    np.logical_or.at(front, which, hit & (t >= 0))
    np.logical_or.at(back, which, hit & (t < 0))
    covered = front | back
    if not covered.any():
        return 0.0, 0
    return float((back & ~front).sum() / covered.sum()), int(covered.sum())


def ray_triangle(origins: np.ndarray, directions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """[Q] signed distance ``t`` along each line ``origin + t · direction`` to its triangle [Q, 3, 3], nan where
    the line misses it (Möller–Trumbore, both ways along the line; by hand in numpy: trimesh's ray queries
    build an R-tree over the whole mesh per call, and here each line meets only the few triangles it is
    paired with)."""
    edge1, edge2 = triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = np.cross(directions, edge2)
    det = np.einsum("ij,ij->i", edge1, p)
    ok = np.abs(det) > 1e-15
    inverse = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins - triangles[:, 0]
    u = np.einsum("ij,ij->i", s, p) * inverse
    q = np.cross(s, edge1)
    v = np.einsum("ij,ij->i", directions, q) * inverse
    t = np.einsum("ij,ij->i", edge2, q) * inverse
    slack = 1e-9  # a line through an edge or a corner meets both triangles there, not neither
    inside = ok & (u >= -slack) & (v >= -slack) & (u + v <= 1 + slack)
    return np.where(inside, t, np.nan)


def ray_pairs(body: np.ndarray, layer: np.ndarray, layer_faces: np.ndarray,
              candidates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(candidate position [Q], layer triangle [Q]): each candidate skin vertex with every layer triangle that has a
    corner within :data:`PAIR_REACH_M` of it in one pose (the mean shape at rest); the layer is bound to the
    skin, so the triangles a skin normal can meet within :data:`COVERAGE_M` in any shape or frame are among them."""
    import torch

    table = torch.as_tensor(layer, dtype=torch.float32)
    faces = torch.as_tensor(layer_faces, dtype=torch.int64)
    which, triangle = [], []
    for start in range(0, len(candidates), 512):
        chunk = torch.as_tensor(body[candidates[start:start + 512]], dtype=torch.float32)
        near = torch.cdist(chunk, table) <= PAIR_REACH_M  # [c, M]
        corner_near = near[:, faces].any(dim=2)  # [c, F]
        rows, columns = torch.nonzero(corner_near, as_tuple=True)
        which.append(rows.numpy() + start)
        triangle.append(columns.numpy())
    return np.concatenate(which or [np.zeros(0, np.int64)]), np.concatenate(triangle or [np.zeros(0, np.int64)])


def candidates(body: np.ndarray, layer: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """The visible body vertices within twice :data:`COVERAGE_M` of the layer in one pose (the mean shape at
    rest): the layer is bound to the skin, so no other vertex comes within reach in another shape or frame,
    and each pose then queries ~1,000 vertices instead of ~13,000."""
    distance, _ = nearest_vertex(body[visible], layer)
    return visible[distance <= 2 * COVERAGE_M]


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """[M, 3] unit area-weighted vertex normals of triangles ``faces`` [F, 3] (counter-clockwise = outward).

    By hand (a sum of face cross products): trimesh's ``vertex_normals`` needs scipy's sparse matrices
    for this and falls back with a warning per call without them."""
    corners = vertices[faces]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])  # length: twice the area
    summed = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(summed, faces[:, k], face)
    return summed / np.maximum(np.linalg.norm(summed, axis=1, keepdims=True), 1e-12)


def nearest_vertex(points: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance [P], index [P]) of the vertex of ``vertices`` [M, 3] nearest each of ``points`` [P, 3].

    Brute force in chunks (``torch.cdist``), as :func:`morph.layers.skin.nearest_body_vertex` does: scipy
    (a k-d tree) is not a dependency of morph, and 13,000 skin vertices against a suit's ~10,000 take ~0.1 s."""
    import torch

    table = torch.as_tensor(vertices, dtype=torch.float32)
    distance, index = np.empty(len(points)), np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), 2048):
        chunk = torch.as_tensor(points[start:start + 2048], dtype=torch.float32)
        best = torch.cdist(chunk, table).min(dim=1)
        distance[start:start + 2048], index[start:start + 2048] = best.values.numpy(), best.indices.numpy()
    return distance, index


def _layer_parts(dressed):
    """(visible body vertex indices, layer triangles re-indexed from 0, kept body triangles) of a body wearing one
    layer."""
    topology = dressed.topology
    n = dressed.num_body_vertices
    corners = topology.polygon_vertices.numpy()
    visible = np.unique(corners[corners < n])
    triangles = topology.triangles.numpy()
    layer_faces = triangles[(triangles >= n).all(axis=1)] - n
    return visible, layer_faces, triangles[(triangles < n).all(axis=1)]


def check_layers(prior, names: list[str], shapes: int = 50, frames: int | None = None,
                 progress=None, clearance: float | None = None, tuck_skin: bool = True) -> list[PokeRow]:
    """One :class:`PokeRow` per asset in ``names`` (module doc).

    ``frames``: the first so many walk frames (None: all). ``clearance``: the layers' lift off the skin
    (``geometry.clearance``; None: its default); ``tuck_skin``: the skin pushed under them (``geometry.tuck_skin``)."""
    import torch

    from morph.animation.asset import asset_target, posed_vertices, rest_vertices
    from morph.animation.mpfb import read_walk_cycle
    from morph.layers.dressing import dress

    coefficients, _ = box_shapes(prior, shapes)
    mean = torch.zeros(prior.bounds[0].numel())
    target = asset_target(prior, mean)
    clip = read_walk_cycle(walk_cycle_path(), target)
    walk_frames = list(range(clip.num_frames if frames is None else min(int(frames), clip.num_frames)))
    rows = []
    for name in names:
        lift = {} if clearance is None else {"clearance": clearance}  # None: dress()'s default, geometry.clearance's
        dressed = dress(prior, [name], tuck_skin=tuck_skin, **lift)
        visible, faces, body_faces = _layer_parts(dressed)
        n = dressed.num_body_vertices
        with torch.no_grad():
            at_rest = dressed.vertices(coefficients.to(prior.bounds[0].device)).cpu().double().numpy()
        mean_rest = rest_vertices(dressed, mean)
        near = candidates(mean_rest[:n], mean_rest[n:], visible)
        pairs = ray_pairs(mean_rest[:n], mean_rest[n:], faces, near)
        posed = posed_vertices(mean_rest, dressed.topology, clip, target, walk_frames)
        results = []  # (share, covered, pose label)
        for index, verts in enumerate(at_rest):
            share, covered = poke_share(verts[:n], verts[n:], faces, body_faces, near, pairs)
            results.append((share, covered, f"shape {index}"))
        for frame, verts in zip(walk_frames, posed):
            share, covered = poke_share(verts[:n], verts[n:], faces, body_faces, near, pairs)
            results.append((share, covered, f"walk frame {frame}"))
        shares = np.array([r[0] for r in results])
        worst = int(shares.argmax())
        kind = "shoes" if name.startswith("shoes") else "suit"
        rows.append(PokeRow(kind=kind, name=name, poses=len(results),
                            covered_mean=float(np.mean([r[1] for r in results])), max_share=float(shares.max()),
                            mean_share=float(shares.mean()), worst_pose=results[worst][2],
                            max_share_shapes=float(shares[:len(at_rest)].max(initial=0.0)),
                            max_share_walk=float(shares[len(at_rest):].max(initial=0.0))))
        if progress is not None:
            progress(rows[-1])
    return rows


def suits_and_shoes() -> list[str]:
    """The catalogue's suits and shoes (clothes that are not hats), in catalogue order."""
    from morph.layers.wear import asset_slot

    from .makehuman_assets import catalogue

    return [asset.name for asset in catalogue().assets()
            if asset.binding is not None and asset_slot(asset) in ("suit", "shoes")]


def format_table(rows: list[PokeRow]) -> str:
    """The rows as a Markdown table (what the docs and a report show), shares in per cent."""
    lines = ["| kind | asset | poses | covered skin vertices (mean) | max % | mean % | worst pose | max % box | "
             f"max % walk | <= {100 * TARGET_SHARE:g} % |", "|---|---|---:|---:|---:|---:|---|---:|---:|---|"]
    for row in rows:
        lines.append(f"| {row.kind} | {row.name} | {row.poses} | {row.covered_mean:.0f} | {100 * row.max_share:.2f} "
                     f"| {100 * row.mean_share:.2f} | {row.worst_pose} | {100 * row.max_share_shapes:.2f} "
                     f"| {100 * row.max_share_walk:.2f} | {'yes' if row.max_share <= TARGET_SHARE else 'no'} |")
    return "\n".join(lines)


def _prior(full: bool):
    from .prior import BodyPrior
    from .testing import SMALL

    config = {} if full else dict(SMALL)
    return BodyPrior(BodyPrior.Config(rig="game_engine", **config))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m morph_body.dress_check", description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", type=int, default=50, help="coefficient vectors in the box (default 50)")
    parser.add_argument("--frames", type=int, default=None, help="the first N walk frames (default: all)")
    parser.add_argument("--assets", nargs="*", default=None, help="asset names (default: every suit and shoe)")
    parser.add_argument("--full", action="store_true", help="the default body prior, not the quick build")
    parser.add_argument("--clearance", type=float, default=None,
                        help="metres the layers are lifted off the skin (geometry.clearance; default its default)")
    parser.add_argument("--no-tuck", action="store_true",
                        help="leave the skin under the layers as it is (geometry.tuck_skin=false)")
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    parser.add_argument("--sheet", type=Path, default=None, help="also write a contact sheet PNG (dress_sheet)")
    args = parser.parse_args(argv)
    if args.shapes < 2:
        parser.error(f"--shapes {args.shapes}: at least 2 (the two height extremes)")
    from .makehuman_assets import download_hint, locate_assets

    if locate_assets() is None:
        parser.exit(1, f"no MakeHuman assets here: {download_hint()}\n")
    start = time.perf_counter()
    prior = _prior(args.full)
    names = args.assets or suits_and_shoes()
    if args.sheet is not None:
        from .dress_sheet import write_dress_sheet

        write_dress_sheet(prior, args.sheet)
    rows = check_layers(prior, names, args.shapes, args.frames, clearance=args.clearance, tuck_skin=not args.no_tuck)
    print(json.dumps([asdict(row) for row in rows], indent=2) if args.json else format_table(rows))
    passed = sum(row.max_share <= TARGET_SHARE for row in rows)
    print(f"\n{passed} of {len(rows)} assets at or below {100 * TARGET_SHARE:g} % poking in every pose "
          f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
