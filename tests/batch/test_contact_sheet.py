"""The contact sheet: one tile per row in row order, missing rows visibly grey."""

from __future__ import annotations

from PIL import Image

from morph.batch.contact_sheet import SheetTile, write_contact_sheet


def test_tiles_keep_row_order_and_aspect_and_missing_rows_are_grey(tmp_path):
    red, blue = tmp_path / "red.png", tmp_path / "blue.png"
    Image.new("RGB", (64, 32), (255, 0, 0)).save(red)
    Image.new("RGB", (64, 32), (0, 0, 255)).save(blue)
    tiles = [SheetTile("0 a red thing", red), SheetTile("1 failed row", None, "failed"),
             SheetTile("2 a blue thing", blue)]
    path = write_contact_sheet(tiles, tmp_path / "sheet.png", tile_width=100, columns=2)
    sheet = Image.open(path).convert("RGB")
    cell_height = 50 + 18  # 100 px wide at the turntables' 2:1 aspect, plus the caption strip
    assert sheet.size == (200, 2 * cell_height)
    assert sheet.getpixel((50, 25)) == (255, 0, 0)
    assert sheet.getpixel((190, 5)) == (200, 200, 200)
    assert sheet.getpixel((50, cell_height + 25)) == (0, 0, 255)
    caption = sheet.crop((0, 50, 100, cell_height))
    assert caption.convert("L").getextrema()[0] < 100  # some text was drawn
    assert not list(tmp_path.glob(".tmp-*"))
