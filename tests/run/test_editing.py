"""Editing runs: coefficients by name (clamped, skeleton refitted, textures kept) and texture swaps."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from morph.errors import ConfigError, OutputExistsError, TopologyMismatchError
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import read_glb
from morph.io.obj import read_obj
from morph.run.editing import edit_run, parse_set_values, swap_texture
from morph.run.folder import load_run
from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior, write_tiny_run

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])


@pytest.fixture(autouse=True)
def tiny():
    with registered_tiny_prior() as cls:
        yield cls


@pytest.fixture
def run(tmp_path):
    return write_tiny_run(tmp_path / "a", COEFFS, texture_seed=1)


def _assert_valid_outputs(folder):
    record = load_run(folder)  # complete, every listed file present with its size
    prior = TinyPrior()
    mesh = read_obj(folder / "mesh.obj")
    assert np.array_equal(mesh.polygon_vertices, prior.topology.polygon_vertices.numpy())
    assert np.array_equal(mesh.world_vertices().astype(np.float32), prior.vertices(record.coefficients[None])[0].numpy())
    assert_valid_gltf(folder / "mesh.glb")
    return record


def test_edit_sets_coefficients_refits_the_skeleton_and_keeps_textures(tmp_path, run):
    result = edit_run(run, {"pc1": -1.64, "pc3": 1.5}, tmp_path / "e")
    record = _assert_valid_outputs(tmp_path / "e")
    assert torch.allclose(record.coefficients, torch.tensor([-1.64, -0.3, 1.5, 0.1]))
    assert [(c.name, c.after) for c in result.changes] == [("pc1", pytest.approx(-1.64)), ("pc3", 1.5)]
    prior = TinyPrior()
    joints = read_glb(tmp_path / "e" / "mesh.glb").joints_world
    assert np.allclose(joints, prior.joints(record.coefficients[None])[0].numpy(), atol=1e-6)
    assert np.abs(joints - read_glb(run / "mesh.glb").joints_world).max() > 0.01
    original = load_run(run)
    assert all(np.array_equal(record.textures[t], original.textures[t]) for t in original.textures)
    kept = torch.load(tmp_path / "e" / "field.pt", weights_only=True)["encoding.table"]
    assert torch.equal(kept, torch.load(run / "field.pt", weights_only=True)["encoding.table"])
    manifest = json.loads((tmp_path / "e" / "run.json").read_text())
    assert manifest["provenance"]["edit"]["from"] == str(run)


def test_values_outside_the_box_are_clamped_with_a_warning(tmp_path, run):
    with pytest.warns(UserWarning, match=r"pc1=100 is outside .*clamped to the upper bound 3"):
        result = edit_run(run, {"pc1": 100.0}, tmp_path / "e")
    assert result.changes[0].clamped
    assert json.loads((tmp_path / "e" / "coefficients.json").read_text())["coefficients"]["pc1"] == 3.0
    with pytest.warns(UserWarning, match=r"pc4=-7 .*lower bound -3"):
        edit_run(run, {"pc4": -7.0}, tmp_path / "f")


def test_unknown_names_and_existing_outputs_are_refused(tmp_path, run):
    with pytest.raises(ConfigError, match=r"unknown coefficient 'pc5'; .* pc1..pc4"):
        edit_run(run, {"pc5": 1.0}, tmp_path / "e")
    with pytest.raises(ConfigError, match="unknown coefficient 'height'"):
        edit_run(run, {"height": 1.0}, tmp_path / "e")
    assert not (tmp_path / "e").exists()
    with pytest.raises(OutputExistsError, match="--overwrite"):
        edit_run(run, {"pc1": 1.0}, run)
    edit_run(run, {"pc1": 1.0}, run, overwrite=True)
    assert load_run(run).coefficients[0] == 1.0


def test_set_syntax_is_parsed_and_checked():
    assert parse_set_values(["pc1=-1.64", "pc2=2.99"]) == {"pc1": -1.64, "pc2": 2.99}
    for bad in ("pc1", "pc1=abc", "pc1=nan"):
        with pytest.raises(ConfigError, match="NAME=NUMBER"):
            parse_set_values([bad])


def test_swap_texture_puts_bs_textures_on_as_shape(tmp_path, run):
    other = write_tiny_run(tmp_path / "b", torch.tensor([2.0, 1.0, -0.5, -2.0]), texture_seed=7)
    swap_texture(run, other, tmp_path / "s")
    record = _assert_valid_outputs(tmp_path / "s")
    shape, look = load_run(run), load_run(other)
    assert torch.equal(record.coefficients, shape.coefficients)
    assert all(np.array_equal(record.textures[t], look.textures[t]) for t in look.textures)
    assert not np.array_equal(record.textures[1001], shape.textures[1001])


def test_swap_texture_keeps_the_shapes_own_material_textures_and_an_edit_bakes_them_again(tmp_path, run,
                                                                                          monkeypatch):
    import morph.run.writer as writer

    other = write_tiny_run(tmp_path / "b", torch.tensor([2.0, 1.0, -0.5, -2.0]), texture_seed=7)
    baked = []
    real_bake = writer._material_pngs
    monkeypatch.setattr(writer, "_material_pngs", lambda *args, **kwargs: baked.append(1) or real_bake(*args, **kwargs))
    swap_texture(run, other, tmp_path / "s")
    assert baked == []  # A's shape and rest pose: its occlusion, roughness and metalness do not change
    for kind in ("orm", "roughness", "metalness"):
        name = f"textures/{kind}.1001.png"
        assert (tmp_path / "s" / name).read_bytes() == (run / name).read_bytes(), name
    edit_run(run, {"pc1": -2.0}, tmp_path / "e")
    assert baked == [1]  # a new shape: the occlusion is baked again


def test_swap_texture_needs_the_same_prior(tmp_path, run):
    class OtherPrior(TinyPrior):
        name = "other"

    with registered_tiny_prior(OtherPrior):
        foreign = write_tiny_run(tmp_path / "o", COEFFS, prior=OtherPrior())
    with pytest.raises(TopologyMismatchError, match=r"prior 'other'.*prior 'tiny'.*same prior"):
        swap_texture(run, foreign, tmp_path / "s")
    assert not (tmp_path / "s").exists()


def test_cli_edit_and_swap_texture(tmp_path, run):
    from morph_cli.app import app

    runner = CliRunner()
    result = runner.invoke(app, ["edit", str(run), "--set", "pc1=-1.64", "--set", "pc2=2.99",
                                 "-o", str(tmp_path / "e"), "--json"])
    assert result.exit_code == 0, result.output
    changes = json.loads(result.stdout)["changes"]
    assert [c["after"] for c in changes] == [-1.64, 1.5] and changes[1]["clamped"]
    assert "clamped to the upper bound 1.5" in " ".join(result.stderr.split())
    result = runner.invoke(app, ["swap-texture", str(tmp_path / "e"), str(run), "-o", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    _assert_valid_outputs(tmp_path / "s")


def test_render_draws_the_turntable_and_keeps_the_folder_complete(tmp_path, run):
    from PIL import Image

    from morph.run.editing import render_run

    path = render_run(run, size=32)
    assert path == run / "turntable.png"
    sheet = np.asarray(Image.open(path).convert("RGB")).astype(np.float64)
    assert sheet.shape == (64, 128, 3)  # 2 rows (albedo, textureless) × 4 views
    color, shape = sheet[:32], sheet[32:]
    assert color.std() > 5 and shape.std() > 5  # the object is there
    grey = np.abs(shape - shape.mean(axis=2, keepdims=True)).max()
    assert grey < 2 and np.abs(color - color.mean(axis=2, keepdims=True)).max() > 20  # only the top row is textured
    assert "turntable.png" in load_run(run).manifest["files"]  # run.json updated, folder still complete


def test_cli_render_writes_the_sheet(tmp_path, run):
    from morph_cli.app import app

    result = CliRunner().invoke(app, ["render", str(run), "-o", str(tmp_path / "sheet.png"), "--size", "16"])
    assert result.exit_code == 0, result.output
    from PIL import Image

    assert Image.open(tmp_path / "sheet.png").size == (64, 32)
