"""A dressed prior: the tiny house wearing two hand-written MakeHuman layers (morph.testing.tiny_layers) as one mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from morph.errors import ConfigError
from morph.layers import WORLD_FRAME, Asset, DressedPrior, choose_outfit, dress, hidden_polygons, read_binding
from morph.protocols import is_rigged, material_regions_of
from morph.testing.tiny_layers import registered_tiny_layers, write_tiny_layers
from morph.testing.tiny_prior import TinyPrior


@pytest.fixture(scope="module")
def layers(tmp_path_factory) -> dict[str, Path]:
    return write_tiny_layers(tmp_path_factory.mktemp("layers"))


@pytest.fixture(scope="module")
def dressed(layers) -> DressedPrior:
    return DressedPrior(TinyPrior(), [read_binding(layers["apron"]), read_binding(layers["cap"])], WORLD_FRAME)


def test_one_mesh_body_then_layers_each_in_its_own_tile(dressed):
    topology = dressed.topology
    assert topology.num_vertices == 9 + 4 + 5
    # the body's 9 polygons less the 4 roof triangles the cap hides, then the apron's quad and the cap's 5
    assert topology.polygon_sizes.tolist() == [4, 4, 4, 4, 4] + [4] + [3, 3, 3, 3, 4]
    assert topology.num_triangles == 5 * 2 + 2 + 4 + 2
    # the roof's tile 1002 is all hidden; the layers follow the prior's highest tile, in wear order
    assert topology.udim_tiles == [1001, 1003, 1004]
    assert dict(topology.tile_names) == {1001: "tiny", 1003: "apron", 1004: "cap"}
    assert topology.vertex_groups["layer.cap"].tolist() == [13, 14, 15, 16, 17]
    assert topology.vertex_groups["top"].tolist() == [8]  # hidden vertices stay: groups keep their indices
    # every render triangle's polygon is one of its own, and each layer's triangles use its own vertices
    corners = torch.split(topology.polygon_vertices, topology.polygon_sizes.tolist())
    for triangle, polygon in zip(topology.triangles.tolist(), topology.triangle_polygon.tolist()):
        assert set(triangle) <= set(corners[polygon].tolist())
    assert dressed.wear == ("apron", "cap") and dressed.name == "tiny"


def test_delete_hidden_false_keeps_the_roof(layers):
    kept = DressedPrior(TinyPrior(), [read_binding(layers["cap"])], WORLD_FRAME, delete_hidden=False)
    assert kept.topology.polygon_sizes.tolist()[:9] == TinyPrior().topology.polygon_sizes.tolist()
    assert kept.topology.udim_tiles == [1001, 1002, 1003]


def test_mpfb2s_rule_drops_only_polygons_around_a_wholly_hidden_vertex():
    # two quads sharing an edge; hiding all of the first quad's corners hides nothing (its corners 1, 2 also
    # belong to the second), hiding the second's too hides both
    sizes, corners = np.array([4, 4]), np.array([0, 1, 2, 3, 1, 4, 5, 2])
    assert hidden_polygons(sizes, corners, np.array([0, 1, 2, 3]), 6).tolist() == [True, False]
    assert hidden_polygons(sizes, corners, np.array([1, 2]), 6).tolist() == [False, False]
    assert hidden_polygons(sizes, corners, np.arange(6), 6).tolist() == [True, True]


def test_layer_skin_rows_sum_to_one_and_are_capped_at_the_rigs_slots(dressed):
    topology = dressed.topology
    weights, joints = topology.skin_weights, topology.skin_joints
    assert weights.shape == (18, 9) and joints.shape == (18, 9)
    torch.testing.assert_close(weights.sum(dim=1), torch.ones(18))
    # apron vertex 3 is bound to a wall top, the apex (nine joints) and the floor corner (joints 9, 0, 1):
    # ten joints between them, capped at nine, the smallest dropped
    apron_last = 9 + 3
    assert int((weights[apron_last] > 0).sum()) == 9
    body = TinyPrior().topology
    torch.testing.assert_close(weights[:9], body.skin_weights)
    # a vertex bound to one body vertex (the cap's apex: the single-index line "8") has its weights
    apex_weights = dict(zip(joints[17].tolist(), weights[17].tolist()))
    expected = dict(zip(body.skin_joints[8].tolist(), body.skin_weights[8].tolist()))
    assert apex_weights == pytest.approx(expected)
    assert is_rigged(dressed)


def test_gradients_through_a_layer_vertex_reach_the_coefficients(dressed):
    coeffs = torch.tensor([[0.3, -0.2, 0.5, 0.1]], dtype=torch.float64, requires_grad=True)

    def cap_top(c):
        return dressed.vertices(c.float())[0, 13:17].double().sum()

    cap_top(coeffs).backward()
    assert coeffs.grad is not None and coeffs.grad.abs().sum() > 0
    step = 1e-3
    numeric = torch.stack([(cap_top(coeffs.detach() + step * e) - cap_top(coeffs.detach() - step * e)) / (2 * step)
                           for e in torch.eye(4, dtype=torch.float64)[:, None]])
    torch.testing.assert_close(coeffs.grad[0], numeric, atol=2e-3, rtol=1e-2)


def test_on_the_mean_shape_each_layer_is_its_own_obj(dressed, layers):
    from morph.io.obj import read_obj

    verts = dressed.vertices(torch.zeros(1, 4))[0].double()
    np.testing.assert_allclose(verts[9:13].numpy(), read_obj(layers["apron"].with_suffix(".obj")).vertices, atol=1e-6)
    np.testing.assert_allclose(verts[13:].numpy(), read_obj(layers["cap"].with_suffix(".obj")).vertices, atol=1e-6)


def test_layers_follow_the_body_and_the_expressions(dressed):
    coeffs = torch.tensor([[1.0, 0.5, 0.0, 0.0]])
    verts = dressed.vertices(coeffs)[0]
    body = TinyPrior().vertices(coeffs)[0]
    torch.testing.assert_close(verts[:9], body)
    # the cap's apex is the body's apex; the apron sits 1 cm (scaled with the body's depth) in front of the front wall
    torch.testing.assert_close(verts[17], body[8])
    assert bool((verts[9:13, 1] < body[0, 1]).all())  # in front (−y) of the front wall
    deltas = dressed.topology.expression_deltas
    assert deltas.shape == (2, 18, 3)
    # "roofUp" lifts the apex 3 cm: the cap's apex follows it exactly
    assert deltas[1, 17, 2].item() == pytest.approx(0.03)


def test_material_regions_give_each_layer_its_materials_roughness(dressed):
    regions = material_regions_of(dressed)
    assert regions.names == ("skin", "layer.apron", "layer.cap")
    assert regions.polygon_region.numel() == dressed.topology.polygon_sizes.numel()
    assert regions.roughness[2] == pytest.approx(0.8)  # cap.mhmat: shininess 0.2
    assert "cap.mhmat" in regions.source


def _asset(kind: str, name: str, *tags: str) -> Asset:
    return Asset(kind=kind, name=name, licence="CC0-1.0", tags=tags, binding=Path(f"{name}.mhclo"))


CATALOGUE = [_asset("clothes", "fedora01", "Hats"), _asset("clothes", "female_casualsuit01", "Female", "Casual"),
             _asset("clothes", "female_elegantsuit01", "Female", "Elegant"),
             _asset("clothes", "female_sportsuit01", "Female", "Sport"),
             _asset("clothes", "male_casualsuit01", "Casual", "Male"),
             _asset("clothes", "male_elegantsuit01", "Male", "Elegant"), _asset("clothes", "male_worksuit01"),
             _asset("clothes", "shoes01", "Shoes"), _asset("clothes", "shoes02", "Shoes"),
             _asset("eyebrows", "eyebrow001", "young"), _asset("eyelashes", "eyelashes01"),
             _asset("hair", "bob01", "Bob", "Short", "Female"), _asset("hair", "long01", "Long", "Female"),
             _asset("hair", "ponytail01", "Female", "Long"), _asset("hair", "short02", "Short", "Male"),
             _asset("teeth", "teeth_base"), _asset("tongue", "tongue01"), _asset("proxymeshes", "proxy741")]


@pytest.mark.parametrize("prompt, expected", [
    ("a woman at a wedding", ["female_elegantsuit01", "shoes01", "eyebrow001", "eyelashes01"]),
    ("a Peruvian soccer player, a girl with a ponytail",
     ["female_sportsuit01", "shoes01", "ponytail01", "eyebrow001", "eyelashes01"]),
    ("an old man in a fedora with short hair",
     ["male_casualsuit01", "shoes01", "fedora01", "short02", "eyebrow001", "eyelashes01"]),
    ("a construction worker, smiling", ["male_worksuit01", "shoes01", "eyebrow001", "eyelashes01"]),
    ("a sea captain", ["female_casualsuit01", "shoes01", "eyebrow001", "eyelashes01"]),
    ("a businessman with a braided beard", ["male_elegantsuit01", "shoes01", "eyebrow001", "eyelashes01"]),
])
def test_auto_outfits_from_the_prompts_words(prompt, expected):
    assert choose_outfit(prompt, CATALOGUE, has_mouth=False) == expected


def test_auto_adds_teeth_only_with_a_mouth():
    chosen = choose_outfit("a smiling woman with long hair", CATALOGUE, has_mouth=True)
    assert chosen == ["female_casualsuit01", "shoes01", "long01", "eyebrow001", "eyelashes01", "teeth_base",
                      "tongue01"]
    assert "teeth_base" not in choose_outfit("a smiling woman", CATALOGUE, has_mouth=False)


def test_wear_rules_name_the_value_and_the_fix(tmp_path):
    with registered_tiny_layers(tmp_path):
        prior = TinyPrior()
        with pytest.raises(ConfigError, match=r"'capp'.*did you mean 'cap'.*morph assets list"):
            dress(prior, ["capp"])
        with pytest.raises(ConfigError, match="two suit layers"):
            dress(prior, ["apron", "apron"])
        with pytest.raises(ConfigError, match="mixes 'auto'"):
            dress(prior, ["auto", "cap"])
        assert dress(prior, []) is prior
        worn = dress(prior, ["auto"], "a house in a hat")
        assert worn.wear == ("apron", "cap")


def test_a_prior_file_without_the_catalogues_template_is_refused(tmp_path):
    """Bindings number template vertices: a prior that does not say it has their template (a body prior
    built before it carried hm08's helpers) would misplace every layer silently."""
    import dataclasses

    from morph.hooks import get_plugin_manager
    from morph.testing.tiny_layers import _CatalogueHook, tiny_catalogue

    hook = _CatalogueHook(dataclasses.replace(tiny_catalogue(tmp_path), template="hm08"))
    get_plugin_manager().register(hook)
    try:
        with pytest.raises(ConfigError, match=r"binds to template 'hm08'.*has no template.*geometry.rebuild=true"):
            dress(TinyPrior(), ["cap"])
    finally:
        get_plugin_manager().unregister(hook)


def test_a_prior_without_a_catalogue_gets_a_clear_error():
    with pytest.raises(ConfigError, match=r"no installed plugin offers one.*leave geometry.wear empty"):
        dress(TinyPrior(), ["cap"])


class TinyWithHelper(TinyPrior):
    """The tiny house with one helper vertex 2 cm above its apex (the template API a body prior with helpers has)."""

    num_template_vertices = 10
    template_body_index = torch.arange(9)

    def template_vertices(self, coeffs: torch.Tensor) -> torch.Tensor:
        body = self.vertices(coeffs)
        return torch.cat([body, body[:, 8:9] + torch.tensor([0.0, 0.0, 0.02])], dim=1)


def test_a_layer_bound_to_a_helper_follows_it_and_takes_its_nearest_skin_vertexs_weights(tmp_path):
    path = tmp_path / "plume.mhclo"
    path.write_text("basemesh tiny\nobj_file plume.obj\nverts 0\n9\n9 8 4 0.5 0.25 0.25 0 0 0\n9\ndelete_verts\n9\n")
    (tmp_path / "plume.obj").write_text("v 0 0 0.32\nv 0 0 0.3\nv 0 0 0.32\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    prior = TinyWithHelper()
    dressed = DressedPrior(prior, [read_binding(path)], WORLD_FRAME)
    coeffs = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    verts = dressed.vertices(coeffs)[0]
    torch.testing.assert_close(verts[9], prior.template_vertices(coeffs)[0, 9])  # the helper, shaped by the prior
    topology = dressed.topology
    torch.testing.assert_close(topology.skin_weights[9], prior.topology.skin_weights[8])  # the apex's weights
    assert topology.polygon_sizes.numel() == 9 + 1  # a hidden helper hides no body polygon


from morph.testing import GeometricPriorTests  # noqa: E402  (the conformance suite, run on a dressed prior)


class TestDressedTinyConforms(GeometricPriorTests):
    """What users of a prior rely on holds for the tiny prior wearing both layers."""

    plugin = TinyPrior

    @pytest.fixture(scope="class")
    @classmethod
    def prior(cls, plugin_config, tmp_path_factory):
        paths = write_tiny_layers(tmp_path_factory.mktemp("conformance-layers"))
        return DressedPrior(cls.plugin(plugin_config), [read_binding(paths["apron"]), read_binding(paths["cap"])],
                            WORLD_FRAME)
