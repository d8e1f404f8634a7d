"""Which UDIM tiles of run A take run B's texture in ``morph swap-texture --part`` (issue #30).

A run's parts are the names its rebuilt prior's ``topology.tile_names`` gives its used tiles
(:func:`morph.export.parts.mesh_parts`): on a dressed body the prior's own tiles are named after the
prior (``"body"``) and each worn layer's tile after its asset (``"male_casualsuit01"``, the names
``run.json`` lists under ``wear``, the "Show <part>" toggles of ``morph view``). A prior whose
topology names no parts is one part named after the prior.

Parts are matched by NAME, never by tile number, because the two runs may wear different outfits:
layers take the tiles after the prior's own, in wear order, so one asset can sit in tile 1003 of A
and 1004 of B. Within a part the tiles pair up as follows:

* the prior's own tiles (those of the bare prior, :func:`morph.layers.lod.bare_prior`) keep their
  numbers in every run of the prior (its UV layout), so A's tile ``t`` takes B's tile ``t``; B must
  show it (a layer of B may hide it, and a hidden tile has no baked texture);
* a layer's tiles (one per layer in :class:`~morph.layers.DressedPrior`) pair up in order.

:func:`swap_tiles` does the matching and raises, before anything is written, a ``ConfigError`` for
a part name either run lacks (with that run's parts and close matches, :func:`morph.hints.did_you_mean`, as ``geometry.wear`` does)
and a ``TopologyMismatchError`` for a part whose tiles do not pair up.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from ..errors import ConfigError, TopologyMismatchError
from ..hints import did_you_mean

__all__ = ["TileSwap", "run_parts", "own_tiles", "swap_tiles"]


@dataclass(frozen=True)
class TileSwap:
    """What a per-part texture swap takes from run B.

    Attributes:
        parts: the part names asked for, each once, in the order given.
        tiles: A's UDIM tile -> B's tile whose texture it takes (only the named parts' tiles).
        body_swapped: whether the named parts cover every part holding the prior's own tiles (the
            bare body), so the albedo field written is B's (module doc of :mod:`morph.run.editing`).
    """

    parts: tuple[str, ...]
    tiles: dict[int, int]
    body_swapped: bool


def run_parts(prior: Any) -> dict[str, tuple[int, ...]]:
    """part name -> its used UDIM tiles (sorted), the body first (module doc)."""
    from ..export.parts import mesh_parts
    from ..export.udim import used_tiles

    parts = mesh_parts(prior.topology)
    if not parts:
        return {str(prior.name): tuple(used_tiles(prior.topology))}
    return {part.name: part.tiles for part in parts}


def own_tiles(prior: Any) -> set[int]:
    """The UDIM tiles of the bare prior (without its layers): their numbers are the same in every run."""
    from ..layers.lod import bare_prior

    return set(int(tile) for tile in bare_prior(prior).topology.udim_tiles)


def _unknown(name: str, parts: Sequence[str], folder: Path, which: str) -> ConfigError:
    listed = ", ".join(repr(part) for part in parts)
    return ConfigError(f"part {name!r}{did_you_mean(name, parts)} is not a part of run {which} ({folder}), whose "
                       f"parts are {listed} "
                       f"(the prior's tile_names: the prior's own name for the body, the asset names of run.json's "
                       f"wear for the layers, as morph view's Show toggles name them)")


def _pair(name: str, tiles_a: tuple[int, ...], tiles_b: tuple[int, ...], own: set[int],
          folder_b: Path) -> dict[int, int]:
    """A's tiles of part ``name`` -> B's (module doc)."""
    pairs = {}
    hidden = [tile for tile in tiles_a if tile in own and tile not in tiles_b]
    if hidden:
        raise TopologyMismatchError(
            f"part {name!r} shows UDIM tiles {hidden} in run A but not in run B ({folder_b}, tiles "
            f"{list(tiles_b)}): B's layers hide them, so B baked no texture there; swap the part from a run that "
            f"shows it, or leave {name!r} out")
    pairs.update({tile: tile for tile in tiles_a if tile in own})
    layer_a = [tile for tile in tiles_a if tile not in own]
    layer_b = [tile for tile in tiles_b if tile not in own]
    if len(layer_a) != len(layer_b):
        raise TopologyMismatchError(
            f"part {name!r} has layer tiles {layer_a} in run A but {layer_b} in run B ({folder_b}); the two "
            f"runs' {name!r} are not the same asset's UV layout")
    pairs.update(zip(layer_a, layer_b))
    return pairs


def swap_tiles(prior_a: Any, prior_b: Any, parts: Sequence[str], folder_a: Path, folder_b: Path) -> TileSwap:
    """Match ``parts`` (names) between run A's rebuilt prior and run B's (module doc).

    Args:
        prior_a, prior_b: the runs' rebuilt priors (:func:`morph.run.folder.rebuild_prior`), of one prior.
        parts: part names; duplicates count once.
        folder_a, folder_b: the run folders, named in errors.
    """
    names = [name for name in dict.fromkeys(str(part).strip() for part in parts) if name]
    if not names:
        raise ConfigError(f"parts {list(parts)!r} names no part; give part names (e.g. the body, {prior_a.name!r}) "
                          f"or leave parts out to swap every texture")
    parts_a, parts_b = run_parts(prior_a), run_parts(prior_b)
    for name in names:
        if name not in parts_a:
            raise _unknown(name, list(parts_a), folder_a, "A")
    for name in names:
        if name not in parts_b:
            raise _unknown(name, list(parts_b), folder_b, "B")
    own = own_tiles(prior_a)
    tiles: dict[int, int] = {}
    for name in names:
        tiles.update(_pair(name, parts_a[name], parts_b[name], own, folder_b))
    body = {name for name, part_tiles in parts_a.items() if own.intersection(part_tiles)}
    return TileSwap(parts=tuple(names), tiles=tiles, body_swapped=body <= set(names))
