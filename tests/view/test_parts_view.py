"""``morph view`` of a run whose mesh is made of parts: a "Show <part>" toggle per part, tested through
the viewer's own objects (as tests/view/test_run_view.py does)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import MorphError
from morph.testing.parts import HOUSE_VERTICES, TinyPartsPrior
from morph.testing.tiny_prior import registered_tiny_prior, write_tiny_run
from tests.view.test_run_view import _read


@pytest.fixture(scope="module")
def parts_run(tmp_path_factory):
    with registered_tiny_prior(TinyPartsPrior):
        yield write_tiny_run(tmp_path_factory.mktemp("runs") / "dressed", prior=TinyPartsPrior()), TinyPartsPrior()


def _positions(data: bytes) -> np.ndarray:
    return np.concatenate([p.positions_world for p in _read(data).primitives])


def test_each_part_has_a_show_toggle_that_hides_only_that_part(server, parts_run):
    from morph.view.run_view import RunView

    folder, prior = parts_run
    view = RunView(server, folder)
    assert list(view.part_toggles) == ["body", "shell"]
    assert [t.label for t in view.part_toggles.values()] == ["Show body", "Show shell"]
    assert all(t.value for t in view.part_toggles.values())  # every part shown at first, the body among them
    verts = prior.vertices(view.coefficients[None])[0].numpy()
    for name, part in (("body", verts[:HOUSE_VERTICES]), ("shell", verts[HOUSE_VERTICES:])):
        positions = _positions(view.scene.part_glb(name))  # one GLB per part, only that part's vertices
        distance = np.linalg.norm(positions[:, None] - part[None], axis=2).min(axis=1)
        assert distance.max() < 1e-5 and len(positions) >= len(part)
    pieces = {piece.name: piece for piece in view.scene.pieces}
    assert pieces["body"].glb.visible and pieces["shell"].glb.visible

    view.set_part_visible("shell", False)
    assert not view.part_toggles["shell"].value and not view.scene.part_shown("shell")
    assert pieces["body"].glb.visible and not pieces["shell"].glb.visible
    view.display.value = "textureless"  # hidden in every display mode
    assert pieces["body"].shaded.visible and not pieces["shell"].shaded.visible
    view.display.value = "wireframe"
    assert pieces["body"].wire.visible and not pieces["shell"].wire.visible
    view.part_toggles["shell"].value = True
    assert pieces["shell"].wire.visible and not pieces["shell"].glb.visible
    view.display.value = "albedo"
    assert pieces["shell"].glb.visible and not pieces["shell"].wire.visible
    with pytest.raises(MorphError, match=r"no mesh part 'hat'; this run's mesh has body, shell"):
        view.set_part_visible("hat", False)
    view.close()


def test_a_shape_slider_reshapes_every_part(server, parts_run):
    from morph.view.run_view import RunView

    folder, prior = parts_run
    view = RunView(server, folder, components=2)
    before = _positions(view.scene.part_glb("shell"))
    view.set_coefficient("pc1", float(prior.bounds[1][0]))
    expected = prior.vertices(view.coefficients[None])[0].numpy()
    np.testing.assert_allclose(view.scene.served_vertices, expected, atol=1e-5)
    assert np.abs(_positions(view.scene.part_glb("shell")) - before).max() > 0.02  # the shell follows the body
    assert torch.equal(view.coefficients[1:], view.record.coefficients[1:])
    view.close()


def test_a_mesh_of_one_part_has_no_part_toggles(server, runs):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    assert view.part_toggles == {} and view.scene.part_names == [] and len(view.scene.pieces) == 1
    view.close()
