"""``OUT_DIR/contact_sheet.png``: one thumbnail per row, so a whole batch can be looked at at once.

Each tile is the row's ``turntable.png`` (front/left/back/right, albedo and textureless, as the
engine writes it) scaled to a common width, with a caption strip naming the row. Rows without a
complete run folder get a grey tile that says so, so the sheet keeps the rows' order and a
missing asset is as visible as a present one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..atomic import atomic_path

__all__ = ["SheetTile", "write_contact_sheet", "TURNTABLE_NAME", "CONTACT_SHEET_NAME"]

TURNTABLE_NAME = "turntable.png"
CONTACT_SHEET_NAME = "contact_sheet.png"

_CAPTION_HEIGHT = 18
_BACKGROUND = (255, 255, 255)
_MISSING = (200, 200, 200)
_FRAME = (225, 225, 225)  # separates tiles whose turntables share a white background


@dataclass(frozen=True)
class SheetTile:
    """``turntable``: the image of a complete row, or None; ``caption``: e.g. ``0003 a knight``."""

    caption: str
    turntable: Path | None
    status: str = "complete"


def write_contact_sheet(tiles: list[SheetTile], path: str | Path, tile_width: int = 384,
                        columns: int = 4) -> Path:
    """Write the sheet (atomically) and return its path.

    Tiles are ``tile_width`` wide; their height follows the first readable turntable's aspect
    ratio (turntables of one batch share their layout), 1:2 when there is none.
    """
    from PIL import Image, ImageDraw

    images = [_open(tile.turntable) for tile in tiles]
    first = next((im for im in images if im is not None), None)
    aspect = first.height / first.width if first is not None else 0.5
    image_height = max(1, round(tile_width * aspect))
    columns = max(1, min(columns, len(tiles)))
    rows = max(1, math.ceil(len(tiles) / columns))
    cell_height = image_height + _CAPTION_HEIGHT
    sheet = Image.new("RGB", (columns * tile_width, rows * cell_height), _BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    for number, (tile, image) in enumerate(zip(tiles, images)):
        left, top = (number % columns) * tile_width, (number // columns) * cell_height
        if image is not None:
            sheet.paste(image.convert("RGB").resize((tile_width, image_height), Image.Resampling.LANCZOS),
                        (left, top))
        else:
            draw.rectangle([left, top, left + tile_width - 1, top + image_height - 1], fill=_MISSING)
            draw.text((left + 8, top + image_height // 2 - 6), tile.status, fill=(90, 90, 90))
        draw.text((left + 4, top + image_height + 3), _fit(draw, tile.caption, tile_width - 8), fill=(0, 0, 0))
        draw.rectangle([left, top, left + tile_width - 1, top + cell_height - 1], outline=_FRAME)
    with atomic_path(path) as tmp:
        sheet.save(tmp, format="PNG")
    return Path(path)


def _open(path: Path | None):
    from PIL import Image, UnidentifiedImageError

    if path is None or not Path(path).is_file():
        return None
    try:
        with Image.open(path) as image:
            image.load()
            return image
    except (OSError, UnidentifiedImageError):
        return None


def _fit(draw, text: str, width: int) -> str:
    """``text`` cut (with "...") to fit ``width`` pixels in the default font."""
    if draw.textlength(text) <= width:
        return text
    while text and draw.textlength(text + "...") > width:
        text = text[:-1]
    return text + "..."
