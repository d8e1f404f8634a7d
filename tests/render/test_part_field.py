"""A field per part (``morph.render.part_field``): each part's points read, and train, only that part's field."""

from __future__ import annotations

import pytest
import torch

from morph.errors import ConfigError
from morph.render.config import FieldConfig
from morph.render.field import AlbedoField
from morph.render.part_field import PartAlbedoField, albedo_field_from_state, part_names_of_state, swap_part_states
from morph.types import MeshTopology

SMALL = FieldConfig(log2_table_size=10, levels=4, hidden=8)


def _field(parts=("house", "apron", "cap")) -> PartAlbedoField:
    torch.manual_seed(0)
    return PartAlbedoField(parts, SMALL)


def test_each_point_reads_its_own_parts_field_and_only_that_field_learns():
    field = _field()
    points = torch.rand(300, 3) - 0.5
    part = torch.randint(0, 3, (300,))
    colors = field(points, part)
    for index, name in enumerate(field.part_names):
        rows = part == index
        assert torch.allclose(colors[rows], field.part(name)(points[rows]), atol=1e-6)
    (colors[part == 2] - 1).pow(2).sum().backward()  # a loss on the cap's points alone
    grads = {name: sum(float(p.grad.abs().sum()) if p.grad is not None else 0.0
                       for p in field.part(name).parameters()) for name in field.part_names}
    assert grads["cap"] > 0 and grads["house"] == 0 and grads["apron"] == 0, grads
    assert torch.equal(field(points[:5], 1), field.part("apron")(points[:5]))  # an int picks one part


def test_a_tile_is_coloured_by_the_part_it_is_named_after_and_unnamed_tiles_by_the_body():
    # three quads side by side, one per tile: 1001 the body, 1002 "apron", 1003 unnamed (a LOD's, say)
    uvs = torch.tensor([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]])
    uvs = torch.cat([uvs + torch.tensor([float(tile), 0.0]) for tile in range(3)])
    corners = torch.arange(12)
    topology = MeshTopology(triangles=torch.tensor([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [8, 9, 10],
                                                    [8, 10, 11]]),
                            polygon_sizes=torch.full((3,), 4), polygon_vertices=corners, uvs=uvs,
                            polygon_uvs=corners, triangle_uvs=torch.tensor([[0, 1, 2], [0, 2, 3], [4, 5, 6],
                                                                            [4, 6, 7], [8, 9, 10], [8, 10, 11]]),
                            triangle_polygon=torch.tensor([0, 0, 1, 1, 2, 2]), num_vertices=12,
                            tile_names={1001: "house", 1002: "apron"})
    field = _field()
    assert field.triangle_parts(topology, "cpu").tolist() == [0, 0, 1, 1, 0, 0]
    assert field.tile_field(topology, 1002) is field.part("apron")
    assert field.tile_field(topology, 1003) is field.body


def test_a_state_rebuilds_its_own_kind_and_a_single_fields_state_colours_every_part_as_before():
    field = _field()
    state = field.state_dict()
    assert part_names_of_state(state) == ["house", "apron", "cap"]
    rebuilt = albedo_field_from_state(SMALL, state)
    assert isinstance(rebuilt, PartAlbedoField) and rebuilt.part_names == field.part_names
    points, part = torch.rand(50, 3) - 0.5, torch.randint(0, 3, (50,))
    assert torch.equal(rebuilt(points, part), field(points, part))

    torch.manual_seed(1)
    single = AlbedoField(SMALL)
    assert not part_names_of_state(single.state_dict())
    assert isinstance(albedo_field_from_state(SMALL, single.state_dict()), AlbedoField)
    field.load_state_dict(single.state_dict())  # an old (one-field) checkpoint of a dressed run
    assert torch.allclose(field(points, part), single(points), atol=1e-6)


def test_swapping_a_parts_state_takes_that_parts_field_from_the_other_run_only():
    a, b = _field(), PartAlbedoField(("house", "apron", "cap"), SMALL)  # b: other random weights
    swapped = swap_part_states(a.state_dict(), b.state_dict(), ["apron"])
    assert list(swapped) == list(a.state_dict())  # the part order stays
    field = albedo_field_from_state(SMALL, swapped)
    points = torch.rand(40, 3) - 0.5
    assert torch.equal(field(points, 1), b(points, 1))
    assert torch.equal(field(points, 0), a(points, 0)) and torch.equal(field(points, 2), a(points, 2))
    # one field for all of b's parts stands for each of them; a one-field run has no parts to swap
    single = AlbedoField(SMALL)
    assert torch.equal(albedo_field_from_state(SMALL, swap_part_states(a.state_dict(), single.state_dict(),
                                                                       ["cap"]))(points, 2), single(points))
    assert swap_part_states(single.state_dict(), a.state_dict(), ["cap"]) is None


def test_part_names_must_be_distinct_and_dotless():
    for parts in ([], ["a", "a"], ["a.b"]):
        with pytest.raises(ConfigError, match="distinct part names"):
            PartAlbedoField(parts, SMALL)
    with pytest.raises(ConfigError, match="no part 'hat'.*'house', 'apron', 'cap'"):
        _field().part("hat")
