"""Do the suits and shoes cover the body they are fitted to? Poke-through over the shape box and the walk cycle.

Run: ``python -m morph_body.dress_check [--json] [--shapes 50] [--assets NAME ...] [--frames N] [--sheet PNG]``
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
* coverage: the visible body vertices whose nearest layer vertex lies within :data:`COVERAGE_M` (3 cm)
  and is not on the layer's open edge (a hem, cuff, collar or the rim of a shoe: skin past the cuff
  has the cuff's rim as its nearest vertex, beside the cloth, not under it), whose cloth there faces the
  way the skin does (skin normal · layer normal > 0: an outer sheet; a lining or the inside of a
  folded cuff faces the skin, and skin is always "outside" it), and that lies within :data:`LATERAL_M`
  of the normal line through that vertex (under it, not beside it); nearest by brute force over the
  layer's vertices in that pose (:func:`nearest_vertex`).
* signed distance of a covered body vertex ``p`` with nearest layer vertex ``v`` and the layer's
  area-weighted vertex normal ``n`` there (:func:`vertex_normals`, outward for MakeHuman's
  counter-clockwise faces): ``s = (v − p) · n``. ``s > 0``: the skin is behind the cloth (inside);
  ``s < 0``: the skin is outside the garment, it pokes through. A vertex pokes when ``s < 0``.
* the share: poking / covered, per pose; the table gives its max over all poses and its mean, and
  the worst pose.

Why nearest *vertex* with its normal and not the nearest point of the surface: the exact query
(trimesh's ``closest_point``) takes ~1 s per pose for ~13,000 skin vertices, ~30 minutes for the
full check; the tangent plane at the nearest vertex is within the cloth's curvature of it (a few
tenths of a millimetre at MakeHuman's 1-2 cm vertex spacing on a limb of 5 cm radius), which decides
only skin that lies within that distance of the cloth. Skin that touches the cloth counts as either.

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

__all__ = ["COVERAGE_M", "LATERAL_M", "TARGET_SHARE", "SEED", "PokeRow", "walk_cycle_path", "box_shapes",
           "poke_share", "candidates", "vertex_normals", "open_edge_vertices", "nearest_vertex", "check_layers",
           "suits_and_shoes", "format_table", "main"]

COVERAGE_M = 0.03
#: the most a covered skin vertex may lie off the normal line through its nearest layer vertex (about half
#: MakeHuman's 1-2 cm vertex spacing on clothes: skin beside the cloth, past a cuff or collar, lies further off)
LATERAL_M = 0.01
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
               candidates: np.ndarray, open_edge: np.ndarray) -> tuple[float, int]:
    """(share of the covered skin with s < 0, number covered) in one pose (module doc).

    body [N, 3], layer [M, 3] world; layer_faces [F, 3] into ``layer``, body_faces [G, 3] into ``body``
    (the kept body triangles); candidates [C]: the visible body vertices that may be covered
    (:func:`candidates`); open_edge [M] bool (:func:`open_edge_vertices`)."""
    layer_normals = vertex_normals(layer, layer_faces)
    skin_normals = vertex_normals(body, body_faces)[candidates]
    points = body[candidates]
    distance, nearest = nearest_vertex(points, layer)
    offset = layer[nearest] - points
    normal = layer_normals[nearest]
    signed = np.einsum("ij,ij->i", offset, normal)
    lateral = np.sqrt(np.maximum(distance ** 2 - signed ** 2, 0.0))
    covered = ((distance <= COVERAGE_M) & ~open_edge[nearest] & (np.einsum("ij,ij->i", skin_normals, normal) > 0)
               & (lateral <= LATERAL_M))
    if not covered.any():
        return 0.0, 0
    return float((signed[covered] < 0).mean()), int(covered.sum())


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


def open_edge_vertices(faces: np.ndarray, count: int) -> np.ndarray:
    """[count] bool: vertices on an edge that only one triangle of ``faces`` uses (a hem, cuff, collar, sole rim)."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, uses = np.unique(edges, axis=0, return_counts=True)
    on_edge = np.zeros(count, dtype=bool)
    on_edge[unique[uses == 1].ravel()] = True
    return on_edge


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
                 progress=None) -> list[PokeRow]:
    """One :class:`PokeRow` per asset in ``names`` (module doc).

    ``frames``: the first so many walk frames (None: all)."""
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
        dressed = dress(prior, [name])
        visible, faces, body_faces = _layer_parts(dressed)
        n = dressed.num_body_vertices
        with torch.no_grad():
            at_rest = dressed.vertices(coefficients.to(prior.bounds[0].device)).cpu().double().numpy()
        mean_rest = rest_vertices(dressed, mean)
        near = candidates(mean_rest[:n], mean_rest[n:], visible)
        edge = open_edge_vertices(faces, len(mean_rest) - n)
        posed = posed_vertices(mean_rest, dressed.topology, clip, target, walk_frames)
        results = []  # (share, covered, pose label)
        for index, verts in enumerate(at_rest):
            share, covered = poke_share(verts[:n], verts[n:], faces, body_faces, near, edge)
            results.append((share, covered, f"shape {index}"))
        for frame, verts in zip(walk_frames, posed):
            share, covered = poke_share(verts[:n], verts[n:], faces, body_faces, near, edge)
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
    rows = check_layers(prior, names, args.shapes, args.frames)
    print(json.dumps([asdict(row) for row in rows], indent=2) if args.json else format_table(rows))
    passed = sum(row.max_share <= TARGET_SHARE for row in rows)
    print(f"\n{passed} of {len(rows)} assets at or below {100 * TARGET_SHARE:g} % poking in every pose "
          f"({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
