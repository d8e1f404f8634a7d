"""The page ``morph view`` serves, in a real browser: headless chromium with software WebGL."""

from __future__ import annotations

import numpy as np
import pytest

from morph.view.server import server_url

from .conftest import center_difference, drawn_fraction, screenshot


@pytest.mark.slow
def test_the_mesh_is_drawn_and_a_shape_slider_redraws_it(server, runs, tiny_prior, tmp_path):
    from PIL import Image

    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    before = screenshot(server_url(server))
    Image.fromarray(before).save(tmp_path / "before.png")
    assert drawn_fraction(before) > 0.05, f"no mesh in the middle of the canvas ({tmp_path / 'before.png'})"
    served = view.scene.served_vertices.copy()
    view.set_coefficient("pc1", float(tiny_prior.bounds[1][0]))  # tallest house the box allows
    assert np.abs(view.scene.served_vertices - served).max() > 0.05
    after = screenshot(server_url(server))
    Image.fromarray(after).save(tmp_path / "after.png")
    assert drawn_fraction(after) > drawn_fraction(before), "the taller house should cover more of the canvas"
    assert center_difference(before, after) > 0.01
