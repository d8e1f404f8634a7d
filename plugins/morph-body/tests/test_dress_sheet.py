"""The dressed contact sheet (``python -m morph_body.dress_check --sheet PNG``): its layout and what each tile shows."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from morph_body.testing import require_makehuman_assets

pytestmark = pytest.mark.slow

SIZE = 48
BAND = 14  # the label strip above each row


def test_two_outfits_per_row_on_both_shapes_then_the_walk_each_tile_dressed(small_body_prior, tmp_path):
    require_makehuman_assets()
    from morph_body.dress_sheet import OUTFITS, TILES_PER_ROW, WALK_FRAMES, write_dress_sheet

    path = write_dress_sheet(small_body_prior, tmp_path / "sheet.png", size=SIZE)
    sheet = np.asarray(Image.open(path).convert("RGB")).astype(int)
    views = 2  # front and side
    rows = 2 * len(OUTFITS) // TILES_PER_ROW + 1
    assert sheet.shape == (rows * (SIZE + BAND), TILES_PER_ROW * views * SIZE, 3)
    assert len(WALK_FRAMES) <= TILES_PER_ROW
    for row in range(rows):
        for tile in range(TILES_PER_ROW):
            y, x = row * (SIZE + BAND) + BAND, tile * views * SIZE
            pixels = sheet[y:y + SIZE, x:x + views * SIZE].reshape(-1, 3)
            drawn = np.abs(pixels - 255).sum(axis=1) > 30
            suit = (pixels[:, 2] > pixels[:, 0] + 40) & drawn  # the suit's blue (PART_COLOURS[1])
            assert drawn.mean() > 0.03, f"tile {tile} of row {row} is empty"
            assert suit.sum() > 0.25 * drawn.sum(), f"tile {tile} of row {row} shows no suit"
    with pytest.raises(Exception, match="exists"):
        write_dress_sheet(small_body_prior, path, overwrite=False)
