"""``morph view BATCH_DIR``: every row of a batch in the gallery, and a picked row opens."""

from __future__ import annotations

import numpy as np
import pytest

from morph.batch.index import BatchIndex, IndexRecord
from morph.errors import MorphError
from morph.testing.tiny_prior import write_tiny_run


@pytest.fixture(scope="module")
def batch(tiny_prior, tmp_path_factory):
    """A 3-row batch: two complete rows (one scored, one with a turntable) and one failed row."""
    from morph.run.editing import render_run

    out = tmp_path_factory.mktemp("batch")
    write_tiny_run(out / "0000-a-red-house")
    write_tiny_run(out / "0001-a-tall-house", coefficients=[2.0, 0.0, 0.0, 0.0], texture_seed=2)
    render_run(out / "0001-a-tall-house", renderer="torch", size=32)
    index = BatchIndex(out / "index.jsonl")
    index.append(IndexRecord(0, "0000-a-red-house", "a red house", "complete", str(out / "0000-a-red-house"),
                             score={"color": 0.31, "shape": 0.27}))
    index.append(IndexRecord(1, "0001-a-tall-house", "a tall house", "complete", str(out / "0001-a-tall-house")))
    index.append(IndexRecord(2, "0002-a-ruin", "a ruin", "failed", str(out / "0002-a-ruin"), error="boom"))
    return out


def test_the_gallery_lists_every_row_with_prompt_status_and_score(server, batch):
    from morph.view.gallery import Gallery

    gallery = Gallery(server, batch)
    assert [(r.row, r.prompt, r.status) for r in gallery.rows] == [
        (0, "a red house", "complete"), (1, "a tall house", "complete"), (2, "a ruin", "failed")]
    captions = [c.content for c in gallery.captions]
    assert "a red house" in captions[0] and "MV-CLIP color 0.310, shape 0.270" in captions[0]
    assert "a ruin" in captions[2] and "failed" in captions[2]
    thumbnails = [np.asarray(t.image) for t in gallery.thumbnails]
    assert thumbnails[1].std() > 0 and thumbnails[2].std() == 0  # a turntable vs the grey "no image" tile
    assert gallery.open_buttons[2].disabled  # a failed row has nothing to open


def test_picking_a_row_opens_it_in_place_of_the_last(server, batch):
    from morph.view.gallery import Gallery

    gallery = Gallery(server, batch)
    gallery.open_buttons[0].value = True  # a click
    first = gallery.view
    assert first.folder.name == "0000-a-red-house"
    gallery.open(1)
    assert gallery.view.folder.name == "0001-a-tall-house" and gallery.view is not first
    assert gallery.view.coefficients[0] == pytest.approx(2.0)
    with pytest.raises(MorphError, match="no row 7"):
        gallery.open(7)
