"""One albedo field per part of a dressed figure: the body, then each worn layer (``appearance.per_part``).

A dressed prior (:class:`morph.layers.outfit.DressedPrior`) draws the body and its layers as one mesh, each
layer in its own UDIM tile named after the asset (``MeshTopology.tile_names``). With one
:class:`~morph.render.field.AlbedoField` for the whole mesh — a function of 3D position — a colour learnt on a
cuff also paints the wrist 3 mm under it, and a loss on one layer's pixels moves the colour of every part
(its MLP and coarse levels are shared). :class:`PartAlbedoField` gives each part its own hash grid and MLP,
each sized as the thesis' single field (``appearance``'s levels, table size and width), so that a part's
pixels train only its own field:

    rgb(x, part) = AlbedoField_part(x)          part 0 = the body (every tile no layer is named after)

The part of a rendered pixel is the part of its triangle (triangle -> UDIM tile -> ``tile_names`` -> part);
a baked tile reads its own part's field. The thesis has no layers (§6.2 names garments as future work),
so this split is morph's; the bare body (one part) keeps the single field, bit for bit.

State: ``state_dict`` keys are ``parts.<part name>.<AlbedoField key>`` in part order, so ``field.pt`` names its
parts and :func:`albedo_field_from_state` rebuilds either kind. A single field's state loads into every part
(the function it stood for, unchanged). Memory: one field per part (12.7 M parameters, 51 MB float32 each at
the defaults, three times that under AdamW); ``appearance.per_part=false`` keeps one field for a dressed run.
"""

from __future__ import annotations

import weakref
from typing import Mapping, Sequence

import torch
from torch import nn

from ..errors import ConfigError
from ..types import MeshTopology
from .config import FieldConfig
from .field import AlbedoField

__all__ = ["PartAlbedoField", "albedo_field_from_state", "part_names_of_state", "swap_part_states"]

#: the state_dict prefix of a per-part field's parts
PREFIX = "parts."


def _triangle_tiles(topology: MeshTopology) -> torch.Tensor:
    """[T] UDIM tile of each render triangle (the tile of its UV centroid, as the baker assigns texels)."""
    uvs = topology.uvs[topology.triangle_uvs.long()].mean(dim=1)
    return 1001 + torch.floor(uvs[:, 0]).long() + 10 * torch.floor(uvs[:, 1]).long()


class PartAlbedoField(nn.Module):
    """rgb = the albedo field of each point's part (module doc).

    Args:
        parts: part names, the body first (the prior's name), then each layer's asset name as
            ``MeshTopology.tile_names`` spells it.
        config: every part's field configuration (``appearance``).

    ``forward(points [P, 3] normalised object coords, part: int | LongTensor [P] = 0) -> rgb [P, 3]``.
    """

    def __init__(self, parts: Sequence[str], config: FieldConfig | None = None) -> None:
        super().__init__()
        parts = [str(name) for name in parts]
        bad = [name for name in parts if not name or "." in name]
        if not parts or bad or len(set(parts)) != len(parts):
            raise ConfigError(f"an albedo field per part needs distinct part names without dots; got {parts}")
        self.part_names = tuple(parts)
        self.parts = nn.ModuleDict({name: AlbedoField(config) for name in parts})
        self.config = self.parts[parts[0]].config
        self._triangle_parts: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

    def part(self, name: str) -> AlbedoField:
        """The field of part ``name``."""
        if name not in self.parts:
            raise ConfigError(f"the albedo field has no part {name!r}; its parts are {list(self.part_names)}")
        return self.parts[name]

    @property
    def body(self) -> AlbedoField:
        """Part 0's field: the body's, which also colours every tile no layer is named after (a LOD's)."""
        return self.parts[self.part_names[0]]

    def forward(self, points: torch.Tensor, part: int | torch.Tensor = 0) -> torch.Tensor:
        fields = list(self.parts.values())
        if not torch.is_tensor(part):
            return fields[int(part)](points)
        part = part.to(device=points.device, dtype=torch.int64)
        order = torch.argsort(part, stable=True)
        counts = torch.bincount(part, minlength=len(fields)).tolist()  # the split sizes: one host read
        pieces = [field(chunk) for field, chunk in zip(fields, points.index_select(0, order).split(counts))
                  if chunk.shape[0]]
        colors = torch.cat(pieces) if pieces else points.new_zeros(0, 3)
        return colors.new_empty(colors.shape).index_copy(0, order, colors)

    def tile_part(self, topology: MeshTopology, tile: int) -> int:
        """The part index of UDIM ``tile`` of ``topology``: the layer the tile is named after, else 0 (the body)."""
        name = (topology.tile_names or {}).get(int(tile))
        return self.part_names.index(name) if name in self.part_names[1:] else 0

    def tile_field(self, topology: MeshTopology, tile: int) -> AlbedoField:
        """The field that colours UDIM ``tile`` of ``topology`` (a tile is one part)."""
        return self.parts[self.part_names[self.tile_part(topology, tile)]]

    def triangle_parts(self, topology: MeshTopology, device: torch.device | str) -> torch.Tensor:
        """[T] int64 part index of each render triangle of ``topology`` (cached per topology and device)."""
        cached = self._triangle_parts.setdefault(topology, {})
        key = str(device)
        if key not in cached:
            tiles = _triangle_tiles(topology)
            lookup = {tile: self.tile_part(topology, tile) for tile in torch.unique(tiles).tolist()}
            parts = torch.tensor([lookup[tile] for tile in tiles.tolist()], dtype=torch.int64)
            cached[key] = parts.to(device)
        return cached[key]

    def parameter_groups(self) -> list[dict]:
        """The parts' encodings in one group and their MLPs in another, as :meth:`AlbedoField.parameter_groups`."""
        groups: dict[str, list] = {}
        for field in self.parts.values():
            for group in field.parameter_groups():
                groups.setdefault(group["name"], []).extend(group["params"])
        return [{"name": name, "params": params} for name, params in groups.items()]

    def load_state_dict(self, state_dict: Mapping[str, torch.Tensor], strict: bool = True, assign: bool = False):
        """A per-part state, or a single field's: loaded into every part (the same colours as before)."""
        if not any(key.startswith(PREFIX) for key in state_dict):
            state_dict = {f"{PREFIX}{name}.{key}": value for name in self.part_names for key, value in state_dict.items()}
        return super().load_state_dict(state_dict, strict=strict, assign=assign)


def part_names_of_state(state: Mapping[str, object]) -> list[str]:
    """The part names of a per-part field's state, in order; [] for a single field's."""
    names: list[str] = []
    for key in state:
        if key.startswith(PREFIX):
            name = key[len(PREFIX):].split(".", 1)[0]
            if name not in names:
                names.append(name)
    return names


def albedo_field_from_state(config: FieldConfig | None, state: Mapping[str, object]) -> nn.Module:
    """An :class:`AlbedoField` or a :class:`PartAlbedoField`, as ``state`` (a ``field.pt``) holds, loaded."""
    names = part_names_of_state(state)
    field = PartAlbedoField(names, config) if names else AlbedoField(config)
    field.load_state_dict({key: torch.as_tensor(value) for key, value in state.items()})
    return field


def swap_part_states(into: Mapping[str, torch.Tensor], source: Mapping[str, torch.Tensor],
                     parts: Sequence[str]) -> dict[str, torch.Tensor] | None:
    """``into``'s field state with the fields of ``parts`` taken from ``source``; None when ``into`` is one field.

    A single-field ``source`` stands for every part (its one function coloured all of them).
    """
    into_names = part_names_of_state(into)
    if not into_names:
        return None
    source_names = part_names_of_state(source)
    out = dict(into)
    for name in parts:
        if name not in into_names:
            continue
        out = {key: value for key, value in out.items() if not key.startswith(f"{PREFIX}{name}.")}
        if source_names:
            if name not in source_names:
                raise ConfigError(f"the albedo field to take part {name!r} from has only {source_names}")
            taken = {key: value for key, value in source.items() if key.startswith(f"{PREFIX}{name}.")}
        else:
            taken = {f"{PREFIX}{name}.{key}": value for key, value in source.items()}
        out.update(taken)
    # keep the part order (field.pt names its parts in it)
    return {key: out[key] for name in into_names for key in out if key.startswith(f"{PREFIX}{name}.")}
