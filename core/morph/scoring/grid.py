"""One comparison image per prompt in the layout of the thesis' Fig. 5.2.

Rows are systems (baselines in the order given, morph last, as the thesis puts its method in the
fourth row); columns are the four views front, left, back, right in colour (albedo × shading),
then the same four textureless (shape) — the renders the scores were computed on. A title row
carries the prompt, a header row the view names, and a label column each system's name with its
two scores. A system without a mesh for the prompt gets a grey row saying so.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont

from ..atomic import write_bytes

__all__ = ["GridRow", "comparison_grid", "write_comparison_grid", "VIEW_NAMES"]

VIEW_NAMES = ("front", "left", "back", "right")
_LABEL_WIDTH = 180
_MISSING_GREY = 200


class GridRow:
    """One system's row: ``color`` and ``shape`` [4, 3, S, S] in [0, 1] (None: no mesh), its scores."""

    def __init__(self, system: str, color: torch.Tensor | None, shape: torch.Tensor | None,
                 scores: Mapping[str, float] | None = None) -> None:
        self.system, self.color, self.shape, self.scores = system, color, shape, dict(scores or {})


def _font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one bitmap size
        return ImageFont.load_default()


def _tiles(views: torch.Tensor) -> np.ndarray:
    """[4, 3, S, S] in [0, 1] -> [S, 4·S, 3] uint8."""
    strip = torch.cat(list(views.clamp(0, 1)), dim=2).permute(1, 2, 0).cpu().numpy()
    return (strip * 255.0 + 0.5).astype(np.uint8)


def comparison_grid(prompt: str, rows: Sequence[GridRow], size: int) -> Image.Image:
    """The Fig. 5.2 image of one prompt (RGB): 2 header rows, then ``len(rows)`` rows of 8 views of ``size``."""
    title_height, header_height = max(28, size // 8), max(22, size // 10)
    width = _LABEL_WIDTH + 8 * size
    height = title_height + header_height + len(rows) * size
    image = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(image)
    draw.text((8, 4), prompt, fill=(0, 0, 0), font=_font(max(14, title_height // 2)))
    header = _font(max(11, header_height // 2))
    for column in range(8):
        kind = "color" if column < 4 else "shape"
        draw.text((_LABEL_WIDTH + column * size + 6, title_height + 3), f"{VIEW_NAMES[column % 4]} · {kind}",
                  fill=(60, 60, 60), font=header)
    label = _font(14)
    for index, row in enumerate(rows):
        top = title_height + header_height + index * size
        if row.color is None or row.shape is None:
            draw.rectangle([_LABEL_WIDTH, top, width - 1, top + size - 1], fill=(_MISSING_GREY,) * 3)
            draw.text((_LABEL_WIDTH + 8, top + size // 2 - 7), "no mesh for this prompt", fill=(0, 0, 0), font=label)
        else:
            image.paste(Image.fromarray(np.concatenate([_tiles(row.color), _tiles(row.shape)], axis=1)),
                        (_LABEL_WIDTH, top))
        draw.text((8, top + size // 2 - 20), row.system, fill=(0, 0, 0), font=label)
        if row.scores:
            draw.text((8, top + size // 2 + 2), f"color {row.scores['color']:.2f}", fill=(60, 60, 60), font=label)
            draw.text((8, top + size // 2 + 20), f"shape {row.scores['shape']:.2f}", fill=(60, 60, 60), font=label)
    return image


def write_comparison_grid(path: str | Path, prompt: str, rows: Sequence[GridRow], size: int) -> Path:
    """Write :func:`comparison_grid` as a PNG, atomically."""
    import io

    buffer = io.BytesIO()
    comparison_grid(prompt, rows, size).save(buffer, format="PNG")
    return write_bytes(Path(path), buffer.getvalue())
