"""``morph swap-texture --part``: one layer's (or the body's) texture from run B on run A, matched by part name.

The runs are the tiny house dressed in the tiny apron and cap (:mod:`morph.testing.tiny_layers`) in
different orders and outfits, so one asset sits in different UDIM tiles in A and B: wearing
``apron, cap`` the tiles are {1001: tiny, 1003: apron, 1004: cap} (the cap hides the roof's 1002),
wearing ``cap, apron`` {1001: tiny, 1003: cap, 1004: apron}, wearing ``apron`` alone {1001: tiny,
1002: tiny, 1003: apron}.
"""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import torch
from PIL import Image

from morph.errors import ConfigError, TopologyMismatchError
from morph.io.gltf import read_glb
from morph.io.obj import read_obj
from morph.run.editing import swap_texture
from morph.run.folder import load_run, rebuild_prior
from morph.testing.tiny_layers import registered_tiny_layers
from morph.testing.tiny_prior import registered_tiny_prior, write_tiny_run
from morph.testing.validators import assert_valid_gltf
from tests.cli.helpers import morph

#: run name -> (what it wears, texture seed, coefficients)
RUNS = {"a": (["apron", "cap"], 1, [0.5, -0.3, 0.2, 0.1]),
        "reversed": (["cap", "apron"], 7, [2.0, 1.0, -0.5, -2.0]),
        "apron": (["apron"], 3, [-1.0, 0.5, 0.0, 0.3]),
        "bare": ([], 5, [0.1, 0.1, 0.1, 0.1])}


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    return tmp_path_factory.mktemp("layers")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, layers):
    folder = tmp_path_factory.mktemp("runs")
    with registered_tiny_prior(), registered_tiny_layers(layers):
        return {name: write_tiny_run(folder / name, torch.tensor(coefficients), texture_seed=seed, wear=wear)
                for name, (wear, seed, coefficients) in RUNS.items()}


@pytest.fixture(autouse=True)
def _tiny_layers(layers):  # the tiny prior is registered by tests/run's conftest
    with registered_tiny_layers(layers):
        yield


def _tiles(run) -> dict[str, list[int]]:
    names = rebuild_prior(load_run(run)).topology.tile_names
    return {part: sorted(t for t, n in names.items() if n == part) for part in dict.fromkeys(names.values())}


def _png_pixels(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _field(folder, part: str) -> torch.Tensor:
    """The (tiny, made-up) table of ``part``'s albedo field in a run's ``field.pt``: a dressed run's holds a field per
    part (appearance.per_part), a bare run's one field for its only part."""
    state = torch.load(folder / "field.pt", weights_only=True)
    return state.get(f"parts.{part}.encoding.table", state.get("encoding.table"))


def test_a_part_takes_bs_texture_of_the_same_part_in_another_tile(tmp_path, runs):
    a, b = runs["a"], runs["reversed"]
    assert _tiles(a) == {"tiny": [1001], "apron": [1003], "cap": [1004]}
    assert _tiles(b) == {"tiny": [1001], "cap": [1003], "apron": [1004]}
    out = swap_texture(a, b, tmp_path / "s", parts=["cap"])
    swapped, shape, look = load_run(out), load_run(a), load_run(b)
    assert sorted(swapped.textures) == [1001, 1003, 1004]
    assert np.array_equal(swapped.textures[1004], look.textures[1003])  # B's cap, in A's cap tile
    assert not np.array_equal(swapped.textures[1004], shape.textures[1004])
    for tile in (1001, 1003):  # A's house and apron
        assert np.array_equal(swapped.textures[tile], shape.textures[tile])
    # the GLB a viewer opens: the cap mesh shows B's cap, the rest A's textures; it still validates
    glb = read_glb(out / "mesh.glb").parts()
    assert np.array_equal(_png_pixels(glb["cap"][0].base_color_png), look.textures[1003])
    assert np.array_equal(_png_pixels(glb["apron"][0].base_color_png), shape.textures[1003])
    assert_valid_gltf(out / "mesh.glb")
    # A's shape, A's own material textures per tile, A's field (the body kept A's skin)
    assert torch.equal(swapped.coefficients, shape.coefficients)
    assert np.allclose(read_obj(out / "mesh.obj").world_vertices(), read_obj(a / "mesh.obj").world_vertices())
    for tile in (1001, 1003, 1004):
        for kind in ("orm", "roughness", "metalness"):
            name = f"textures/{kind}.{tile}.png"
            assert (out / name).read_bytes() == (a / name).read_bytes(), name
    # A's fields of the house and the apron, B's of the cap (appearance.per_part)
    assert [_field(out, part).tolist() for part in ("tiny", "apron", "cap")] == \
        [_field(a, "tiny").tolist(), _field(a, "apron").tolist(), _field(b, "cap").tolist()]
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["provenance"]["swap_texture"] == {"shape_from": str(a), "textures_from": str(b), "parts": ["cap"]}
    assert manifest["wear"] == ["apron", "cap"]


@pytest.mark.parametrize("source", ["apron", "bare"])
def test_bs_skin_goes_on_a_run_wearing_another_outfit_with_bs_field(tmp_path, runs, source):
    a, b = runs["a"], runs[source]
    out = swap_texture(a, b, tmp_path / "s", parts=["tiny"])  # the body: the prior's own name
    swapped, shape, look = load_run(out), load_run(a), load_run(b)
    assert np.array_equal(swapped.textures[1001], look.textures[1001])
    for tile in (1003, 1004):  # A's apron and cap, though B has a 1003 of its own (its apron, or none)
        assert np.array_equal(swapped.textures[tile], shape.textures[tile])
    assert 1002 not in swapped.textures  # A's cap still hides the roof
    # the body's field is B's (the LODs are baked from it), the layers' A's
    assert torch.equal(_field(out, "tiny"), _field(b, "tiny"))
    assert torch.equal(_field(out, "cap"), _field(a, "cap")) and not torch.equal(_field(out, "cap"), _field(b, "tiny"))
    assert_valid_gltf(out / "mesh.glb")


def test_several_parts_by_name_and_a_whole_swap_warns_when_the_outfits_differ(tmp_path, runs):
    a, b = runs["a"], runs["reversed"]
    out = swap_texture(a, b, tmp_path / "s", parts=["apron", "tiny", "apron"])
    swapped, look = load_run(out), load_run(b)
    assert np.array_equal(swapped.textures[1001], look.textures[1001])  # the body: the prior's own tile
    assert np.array_equal(swapped.textures[1003], look.textures[1004])  # A's apron tile, B's apron
    assert np.array_equal(swapped.textures[1004], load_run(a).textures[1004])  # A's cap
    assert json.loads((out / "run.json").read_text())["provenance"]["swap_texture"]["parts"] == ["apron", "tiny"]
    with pytest.warns(UserWarning, match=r"wears \['apron', 'cap'\] .* wears \['cap', 'apron'\].*--part"):
        swap_texture(a, b, tmp_path / "whole")


@pytest.mark.parametrize("shape, look, parts, error, words", [
    ("a", "reversed", ["cpa"], ConfigError, ["'cpa'", "run A", "'tiny', 'apron', 'cap'", "did you mean 'cap'",
                                             "tile_names", "wear"]),
    ("a", "apron", ["apron", "cap"], ConfigError, ["'cap'", "run B", "'tiny', 'apron'"]),
    ("bare", "a", ["cap"], ConfigError, ["'cap'", "run A", "'tiny'"]),
    # A shows the roof (tile 1002), B's cap hides it: B baked no texture there
    ("apron", "a", ["tiny"], TopologyMismatchError, ["'tiny'", "[1002]", "hide"]),
    ("a", "reversed", [" ", ""], ConfigError, ["names no part"]),
])
def test_bad_parts_are_refused_before_anything_is_written(tmp_path, runs, shape, look, parts, error, words):
    with pytest.raises(error) as caught:
        swap_texture(runs[shape], runs[look], tmp_path / "s", parts=parts)
    message = " ".join(str(caught.value).split())
    assert all(word in message for word in words), message
    assert not (tmp_path / "s").exists()


def test_cli_swaps_the_parts_given_repeated_or_comma_separated(monkeypatch, capsys, tmp_path, runs):
    a, b = runs["a"], runs["reversed"]
    assert morph(monkeypatch, "swap-texture", a, b, "-o", tmp_path / "s", "--part", "cap,apron") == 0
    swapped, look = load_run(tmp_path / "s"), load_run(b)
    assert np.array_equal(swapped.textures[1004], look.textures[1003])
    assert np.array_equal(swapped.textures[1003], look.textures[1004])
    assert np.array_equal(swapped.textures[1001], load_run(a).textures[1001])
    assert json.loads((tmp_path / "s" / "run.json").read_text())["provenance"]["swap_texture"]["parts"] == \
        ["cap", "apron"]
    capsys.readouterr()
    assert morph(monkeypatch, "swap-texture", a, b, "-o", tmp_path / "t", "--part", "cap", "--part", "shoes") == 1
    err = " ".join(capsys.readouterr().err.split())
    assert "'shoes'" in err and "'tiny', 'apron', 'cap'" in err and "Traceback" not in err
    assert not (tmp_path / "t").exists()
