"""DressedPrior.with_hidden_body: the export view with every body polygon (``export.hidden_body=keep``)."""

from __future__ import annotations

import pytest
import torch

from morph.layers import WORLD_FRAME, DressedPrior, read_binding
from morph.protocols import material_regions_of
from morph.testing.tiny_layers import write_tiny_layers
from morph.testing.tiny_prior import TinyPrior

TOPOLOGY_ROWS = ("triangles", "polygon_sizes", "polygon_vertices", "uvs", "polygon_uvs", "triangle_uvs",
                 "triangle_polygon", "skin_joints", "skin_weights")


@pytest.fixture(scope="module")
def bindings(tmp_path_factory):
    layers = write_tiny_layers(tmp_path_factory.mktemp("layers"))
    return [read_binding(layers["apron"]), read_binding(layers["cap"])]


def test_the_view_is_the_mesh_that_deletes_nothing(bindings):
    dressed = DressedPrior(TinyPrior(), bindings, WORLD_FRAME)
    whole = DressedPrior(TinyPrior(), bindings, WORLD_FRAME, delete_hidden=False)
    view = dressed.with_hidden_body()
    assert view.topology.num_triangles == whole.topology.num_triangles > dressed.topology.num_triangles
    for row in TOPOLOGY_ROWS:  # the layers' polygons follow the body's, their indices moved by the roof put back
        assert torch.equal(getattr(view.topology, row), getattr(whole.topology, row)), row
    assert dict(view.topology.tile_names) == dict(whole.topology.tile_names) == {
        1001: "tiny", 1002: "tiny", 1003: "apron", 1004: "cap"}  # the roof's tile is back, named the body's
    assert torch.equal(material_regions_of(view).polygon_region, material_regions_of(whole).polygon_region)
    # the same shape: one vertex list serves what is drawn and what is exported
    coefficients = torch.tensor([[0.3, -0.2, 0.5, 0.1]])
    assert torch.equal(view.vertices(coefficients), dressed.vertices(coefficients))
    # the drawn prior is untouched
    assert dressed.topology.udim_tiles == [1001, 1003, 1004] and dressed.delete_hidden
    assert view.wear == dressed.wear and view.with_hidden_body() is view and whole.with_hidden_body() is whole


def test_a_prior_that_draws_the_hidden_parts_exports_without_them_by_default(bindings):
    from morph.run.wear import export_view

    dressed = DressedPrior(TinyPrior(), bindings, WORLD_FRAME)
    whole = DressedPrior(TinyPrior(), bindings, WORLD_FRAME, delete_hidden=False)
    view = whole.without_hidden_body()
    assert view.topology.num_triangles == dressed.topology.num_triangles < whole.topology.num_triangles
    for row in TOPOLOGY_ROWS:  # the layers' polygon indices move back by the roof taken out
        assert torch.equal(getattr(view.topology, row), getattr(dressed.topology, row)), row
    assert dict(view.topology.tile_names) == dict(dressed.topology.tile_names) == {1001: "tiny", 1003: "apron",
                                                                                   1004: "cap"}
    assert torch.equal(material_regions_of(view).polygon_region, material_regions_of(dressed).polygon_region)
    assert whole.topology.num_triangles == 18 + 4 and whole.delete_hidden is False  # what is drawn is untouched
    # export.hidden_body alone decides what is written, whichever geometry.delete_hidden drew
    delete, keep = {"export": {"hidden_body": "delete"}}, {"export": {"hidden_body": "keep"}}
    assert export_view(whole, delete).topology.num_triangles == export_view(dressed, delete).topology.num_triangles
    assert export_view(dressed, keep).topology.num_triangles == export_view(whole, keep).topology.num_triangles
    assert export_view(dressed, None) is dressed and view.without_hidden_body() is view
