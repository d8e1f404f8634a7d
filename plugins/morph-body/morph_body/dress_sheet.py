"""A contact sheet of dressed bodies: four outfits on two body shapes, and frames of a dressed walk.

``python -m morph_body.dress_check --sheet PNG`` writes it (atomically, claimed per the overwrite rule
through :func:`morph.owned_folder.claim_file`). Each tile is a front and a side view
(:func:`morph.animation.preview.render_frames`, the torch renderer by default) with flat colours per part
(:data:`PART_COLOURS`: skin, then each layer in wear order), so a reader sees at once where each layer
sits: a suit on the torso and limbs, shoes on the feet, hair on the head, brows above the eyes.

Layout: two outfits (:data:`OUTFITS`) per row, two tiles each (the mean shape, then the box corner
that changes the height most: :func:`morph_body.dress_poses.box_shapes`), then one row of the last
outfit walking (:data:`WALK_FRAMES` of MPFB2's walk cycle on the mean shape). Each tile is labelled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["OUTFITS", "WALK_FRAMES", "PART_COLOURS", "part_colours", "dress_sheet", "write_dress_sheet"]

#: four outfits of the makehuman catalogue: a suit, shoes, hair, brows (and lashes)
OUTFITS = (
    ("male_casualsuit01", "shoes01", "short02", "eyebrow001"),
    ("female_elegantsuit01", "shoes05", "bob01", "eyebrow010", "eyelashes01"),
    ("male_worksuit01", "shoes03", "short04", "eyebrow002"),
    ("female_sportsuit01", "shoes06", "ponytail01", "eyebrow006", "eyelashes02"),
)
WALK_FRAMES = (0, 10, 20, 30)
#: tiles in a row of the sheet: two outfits, each on both shapes
TILES_PER_ROW = 4
#: rgb in [0, 1]: skin, then the layers in wear order
PART_COLOURS = ((0.85, 0.70, 0.60), (0.20, 0.35, 0.75), (0.15, 0.15, 0.15), (0.55, 0.30, 0.10),
                (0.90, 0.10, 0.10), (0.10, 0.60, 0.20))


def part_colours(dressed) -> np.ndarray:
    """[N + ΣM, 3] per-vertex colours: the body's vertices skin-coloured, each layer's its own colour."""
    colours = np.tile(np.asarray(PART_COLOURS[0], np.float32), (dressed.topology.num_vertices, 1))
    groups = dressed.topology.vertex_groups
    for index, name in enumerate(dressed.wear):
        colours[np.asarray(groups[f"layer.{name}"])] = PART_COLOURS[1 + index % (len(PART_COLOURS) - 1)]
    return colours


def _available(outfit: tuple[str, ...]) -> list[str]:
    from morph.layers.wear import asset_slot  # noqa: F401  (the catalogue's rules apply in dress())

    from .makehuman_assets import catalogue

    present = {asset.name for asset in catalogue().assets() if asset.binding is not None}
    return [name for name in outfit if name in present]


def dress_sheet(prior, size: int = 192, renderer=None):
    """The sheet (module doc) as a PIL image; ``prior``: the body prior (rigged, for the walk)."""
    import torch
    from PIL import Image, ImageDraw

    from morph.animation.asset import asset_target, posed_vertices, rest_vertices
    from morph.animation.mpfb import read_walk_cycle
    from morph.animation.preview import render_frames
    from morph.config import default_plugin
    from morph.layers.dressing import dress

    from .dress_poses import box_shapes, walk_cycle_path

    renderer = renderer or default_plugin("renderer", "torch")
    shapes, _ = box_shapes(prior, 2)
    mean = torch.zeros(prior.bounds[0].numel())
    coefficients = [mean, shapes[1]]  # the mean, and the taller end of the height component
    tiles, labels = [], []  # one tile per (outfit, shape): its views side by side
    dressed = None
    for outfit in OUTFITS:
        names = _available(outfit)
        dressed = dress(prior, names)
        colours = torch.as_tensor(part_colours(dressed))
        posed = np.stack([rest_vertices(dressed, c) for c in coefficients])
        tiles += list(render_frames(posed, dressed.topology, renderer, albedo=colours, size=size))  # [V, s, s, 3] each
        labels += [f"{'+'.join(names)} · mean", f"{names[0]} · tall corner"]
    target = asset_target(prior, mean)
    clip = read_walk_cycle(walk_cycle_path(), target)
    frames = [f for f in WALK_FRAMES if f < clip.num_frames]
    walk = posed_vertices(rest_vertices(dressed, mean), dressed.topology, clip, target, frames)
    walk_tiles = list(render_frames(walk, dressed.topology, renderer, albedo=torch.as_tensor(part_colours(dressed)),
                                    size=size))
    per_row = max(TILES_PER_ROW, len(walk_tiles))
    rows = [(tiles[i:i + per_row], labels[i:i + per_row]) for i in range(0, len(tiles), per_row)]
    rows.append((walk_tiles, [f"walk frame {f}" for f in frames]))
    views = tiles[0].shape[0]
    band = 14
    sheet = Image.new("RGB", (per_row * views * size, len(rows) * (size + band)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for r, (images, names) in enumerate(rows):
        for t, tile in enumerate(images):
            x, y = t * views * size, r * (size + band)
            sheet.paste(Image.fromarray(np.ascontiguousarray(np.concatenate(list(tile), axis=1))), (x, y + band))
            draw.text((x + 3, y + 1), names[t][:60], fill=(40, 40, 40))
    return sheet


def write_dress_sheet(prior, path: str | Path, overwrite: bool = True, size: int = 192) -> Path:
    """Write :func:`dress_sheet` to ``path`` (PNG) atomically; returns ``path``."""
    from morph.atomic import atomic_path
    from morph.owned_folder import claim_file

    path = Path(path)
    with claim_file(path, "python -m morph_body.dress_check", overwrite=overwrite, option="--sheet",
                    example="dress-sheet.png"):
        image = dress_sheet(prior, size)
        with atomic_path(path) as tmp:
            image.save(tmp, format="PNG")
    return path
