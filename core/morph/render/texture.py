"""Albedo from UDIM texture images: baked run outputs and foreign OBJ/GLB meshes render like fields."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Union

import numpy as np
import torch

from ..types import MeshTopology

__all__ = ["TextureAlbedo"]


@dataclass(frozen=True, eq=False)
class TextureAlbedo:
    """Albedo from UDIM textures, e.g. a run's baked output or a foreign OBJ/GLB's base colour.

    Attributes:
        uvs: [F, 3, 2] UV of every triangle corner, with UDIM offsets (u in [0, 10), v >= 0).
        textures: UDIM tile -> image [H, W, 3 or 4] or [H, W] (uint8, or float in [0, 1]); row 0
            is v = 1; alpha is ignored. Points on a tile without an image get mid grey.
    """

    uvs: torch.Tensor
    textures: Mapping[int, Union[np.ndarray, torch.Tensor]]
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_topology(cls, topology: MeshTopology,
                      textures: Mapping[int, Union[np.ndarray, torch.Tensor]]) -> "TextureAlbedo":
        """Texture albedo with the topology's own per-corner UVs (``uvs[triangle_uvs]``)."""
        return cls(uvs=topology.uvs[topology.triangle_uvs], textures=textures)

    def _image(self, tile: int, device: torch.device) -> torch.Tensor:
        key = (tile, str(device))
        if key not in self._cache:
            image = torch.as_tensor(np.asarray(self.textures[tile]))
            image = image.float() / 255.0 if image.dtype == torch.uint8 else image.float()
            if image.dim() == 2:  # a grey image
                image = image[..., None].expand(-1, -1, 3)
            self._cache[key] = image.permute(2, 0, 1)[None, :3].contiguous().to(device)
        return self._cache[key]

    def sample(self, uv: torch.Tensor) -> torch.Tensor:
        """Bilinear colours [P, 3] at [P, 2] UVs (differentiable w.r.t. ``uv``)."""
        cell = torch.floor(uv.detach())
        tile = 1001 + cell[:, 0].long() + 10 * cell[:, 1].long()
        local = uv - cell
        rgb = torch.full((uv.shape[0], 3), 0.5, dtype=uv.dtype, device=uv.device)
        for number in torch.unique(tile).tolist():
            if number not in self.textures:
                continue
            rows = torch.nonzero(tile == number).squeeze(1)
            grid = torch.stack([2 * local[rows, 0] - 1, 1 - 2 * local[rows, 1]], dim=-1)
            image = self._image(number, uv.device).to(uv.dtype)
            sampled = torch.nn.functional.grid_sample(image, grid[None, None], mode="bilinear",
                                                      padding_mode="border", align_corners=False)
            rgb = rgb.index_put((rows,), sampled[0, :, 0].T)
        return rgb
