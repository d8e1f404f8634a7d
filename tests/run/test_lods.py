"""Levels of detail (``export.lods``): a proxy mesh of the tiny catalogue written beside a run's main files."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from PIL import Image

from morph.config import default_plugin
from morph.errors import ConfigError
from morph.io.gltf import read_glb
from morph.io.obj import read_obj
from morph.layers.lod import build_lods
from morph.prior import box_inverse
from morph.render.bake import bake_textures
from morph.render.cameras import normalization, normalize_vertices
from morph.render.field import AlbedoField
from morph.run.editing import edit_run
from morph.run.folder import is_complete, load_run, rebuild_prior
from morph.run.resolve import section_config
from morph.run.writer import write_run_outputs
from morph.testing.tiny_layers import registered_tiny_layers
from morph.testing.tiny_prior import TinyPrior
from morph.testing.validators import assert_valid_gltf

COEFFS = torch.tensor([0.5, -0.3, 0.2, 0.1])
RESOLUTION = 64


@pytest.fixture(autouse=True)
def tiny(tmp_path):
    with registered_tiny_layers(tmp_path / "assets", proxies=True) as catalogue:  # tiny_plugins: the prior
        yield catalogue


def _config(prior, lods, rest_pose="A"):
    return OmegaConf.create({"geometry": {"name": prior.name, "seed": prior.config.seed},
                             "run": {"seed": 0, "texture_resolution": RESOLUTION, "texture_padding": 2},
                             "optim": {"clip_box": True},
                             "appearance": {"levels": 2, "base_resolution": 2, "log2_table_size": 8, "hidden": 16},
                             "export": {"lods": list(lods), "rest_pose": rest_pose}})


def _write(folder, lods=("house5",), rest_pose="A", coefficients=COEFFS, seed=3):
    prior = TinyPrior()
    config = _config(prior, lods, rest_pose)
    torch.manual_seed(seed)
    field = AlbedoField(section_config(config, "appearance"))
    with torch.no_grad():  # a coarse grid with large features: colours that vary smoothly over the house
        field.encoding.table.uniform_(-4.0, 4.0)
        field.mlp[2].weight.mul_(4.0)
    renderer = default_plugin("renderer", "torch")
    textures = bake_textures(prior.topology, prior.vertices(coefficients[None])[0], field, RESOLUTION, renderer,
                             padding=2)
    write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, *prior.bounds), textures,
                      field.state_dict(), config, renderer=renderer)
    return prior, field


def test_lod_files_counts_and_skin(tmp_path):
    _write(tmp_path / "run")
    folder = tmp_path / "run"
    assert is_complete(folder)
    manifest = json.loads((folder / "run.json").read_text())
    [entry] = manifest["lods"]
    assert (entry["name"], entry["vertices"], entry["faces"]) == ("house5", 5, 5)
    assert {"lods/house5.glb", "lods/house5.usdc", "lods/house5.obj", "lods/house5.mtl",
            "lods/textures/house5.albedo.1001.png", "lods/textures/house5.orm.1001.png"} <= set(entry["files"])
    assert set(entry["files"]) <= set(manifest["files"])  # is_complete covers them
    assert read_obj(folder / "lods" / "house5.obj").num_vertices == 5
    assert_valid_gltf(folder / "lods" / "house5.glb")
    [lod] = build_lods(["house5"], TinyPrior())
    sums = lod.topology.skin_weights.sum(dim=1)
    assert torch.allclose(sums, torch.ones_like(sums), atol=1e-6)
    (folder / "lods" / "house5.glb").write_bytes(b"changed")  # a changed LOD file: the folder reads as damaged
    assert not is_complete(folder)


def test_a_lod_carries_the_priors_expressions_through_its_binding(tmp_path):
    """The tiny prior's jawOpen lowers house vertices 0 and 1 by 2 cm, roofUp lifts vertex 8 by 3 cm: the proxy's
    corners 0 and 1 are bound to those alone, its apex to vertices 4, 6, 8 with weights 0.25, 0.25, 0.5."""
    [lod] = build_lods(["house5"], TinyPrior())
    assert lod.topology.expression_names == TinyPrior().topology.expression_names == ("jawOpen", "roofUp")
    deltas = lod.topology.expression_deltas
    assert deltas.shape == (2, 5, 3)
    expected = torch.zeros(2, 5, 3)
    expected[0, [0, 1], 2] = -0.02
    expected[1, 4, 2] = 0.5 * 0.03
    assert torch.allclose(deltas, expected, atol=1e-6), deltas
    _write(tmp_path / "run")  # and the LOD's files hold them as morph targets
    assert read_glb(tmp_path / "run" / "lods" / "house5.glb").target_names == ["jawOpen", "roofUp"]


def test_lod_shares_the_skeleton(tmp_path):  # the tiny rig has no humanoid map for T: the body test re-binds
    _write(tmp_path / "run")
    main, lod = read_glb(tmp_path / "run" / "mesh.glb"), read_glb(tmp_path / "run" / "lods" / "house5.glb")
    assert lod.joint_names == main.joint_names
    assert np.allclose(lod.joints_world, main.joints_world, atol=1e-6)
    assert np.allclose(lod.inverse_bind_matrices, main.inverse_bind_matrices, atol=1e-6)


def test_lod_colours_are_the_fields_in_the_main_meshs_frame(tmp_path):
    prior, field = _write(tmp_path / "run")
    [lod] = build_lods(["house5"], prior)
    png = (tmp_path / "run" / "lods" / "textures" / "house5.albedo.1001.png").read_bytes()
    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.float64) / 255.0
    topology = lod.topology
    with torch.no_grad():
        points = lod.vertices(COEFFS[None])[0].double().numpy()
    # per triangle: the texel holding its UV centroid, that texel's centre in UV, and the 3D point there
    corners_uv = topology.uvs[topology.triangle_uvs].double().numpy()  # [F, 3, 2]
    centroid = corners_uv.mean(axis=1)
    column, row = np.floor(centroid[:, 0] * RESOLUTION), np.floor((1.0 - centroid[:, 1]) * RESOLUTION)
    centre = np.stack([(column + 0.5) / RESOLUTION, 1.0 - (row + 0.5) / RESOLUTION], axis=1)
    edges = np.stack([corners_uv[:, 1] - corners_uv[:, 0], corners_uv[:, 2] - corners_uv[:, 0]], axis=2)  # [F, 2, 2]
    second_third = np.linalg.solve(edges, (centre - corners_uv[:, 0])[..., None])[..., 0]
    bary = np.concatenate([1.0 - second_third.sum(axis=1, keepdims=True), second_third], axis=1)
    assert (bary > 0).all()  # the centres lie inside their triangles: no gutter texel is compared
    surface = torch.as_tensor(np.einsum("fkc,fk->fc", points[topology.triangles.numpy()], bary), dtype=torch.float32)
    baked = image[row.astype(int), column.astype(int)]
    with torch.no_grad():
        main = prior.vertices(COEFFS[None])[0]
        expected = field(normalize_vertices(surface, *normalization(main))).double().numpy()
        own_frame = field(normalize_vertices(surface, *normalization(surface.new_tensor(points)))).double().numpy()
    assert np.abs(baked - expected).max() < 2.5 / 255  # the PNG's rounding and float error
    assert np.abs(own_frame - expected).max() > 5 / 255  # the frame matters: the LOD's own would fail the check above


def test_edit_refits_the_lods(tmp_path):
    _write(tmp_path / "run")
    edit_run(tmp_path / "run", {"pc1": -1.5}, tmp_path / "edited")
    record = load_run(tmp_path / "edited")
    [lod] = build_lods(["house5"], TinyPrior())
    expected = lod.vertices(record.coefficients[None])[0].numpy()
    written = read_obj(tmp_path / "edited" / "lods" / "house5.obj").world_vertices()
    assert np.allclose(written, expected, atol=1e-5)
    before = read_obj(tmp_path / "run" / "lods" / "house5.obj").world_vertices()
    assert np.abs(written - before).max() > 0.005
    assert json.loads((tmp_path / "edited" / "run.json").read_text())["lods"][0]["name"] == "house5"


def test_swap_texture_rebakes_the_lods_from_the_other_runs_field(tmp_path):
    from morph.run.editing import swap_texture

    _write(tmp_path / "a")
    _write(tmp_path / "b", coefficients=torch.tensor([-0.5, 0.3, 0.0, 0.0]), seed=7)
    swap_texture(tmp_path / "a", tmp_path / "b", tmp_path / "swapped")
    albedo = "lods/textures/house5.albedo.1001.png"
    read = lambda folder: np.asarray(Image.open(folder / albedo).convert("RGB"), np.float64)  # noqa: E731
    swapped, a, b = read(tmp_path / "swapped"), read(tmp_path / "a"), read(tmp_path / "b")
    assert is_complete(tmp_path / "swapped")
    assert np.abs(swapped - b).mean() < np.abs(swapped - a).mean()  # B's colours on A's shape
    assert np.allclose(read_obj(tmp_path / "swapped" / "lods" / "house5.obj").world_vertices(),
                       read_obj(tmp_path / "a" / "lods" / "house5.obj").world_vertices(), atol=1e-6)


@pytest.mark.parametrize("names, words", [(["cap"], ["'cap'", "house5", "morph assets list"]),
                                          (["nope"], ["'nope'", "house5", "morph assets list"]),
                                          (["house5", "house5"], ["twice"])])
def test_bad_lod_names_are_refused_before_anything_is_written(tmp_path, names, words):
    with pytest.raises(ConfigError) as caught:
        _write(tmp_path / "run", lods=names)
    assert all(word in str(caught.value) for word in words)
    assert not (tmp_path / "run").exists()


def test_run_refuses_a_bad_lod_before_it_starts(tmp_path, tiny_config):
    from morph.run.session import build_session

    config = tiny_config(tmp_path / "out", "export.lods=[nope]")
    with pytest.raises(ConfigError, match="'nope'"):
        build_session(config)


def test_a_dressed_priors_lod_fits_the_bare_body(tiny):
    from morph.layers.dressing import dress

    dressed = dress(TinyPrior(), ["cap"])
    [on_dressed] = build_lods(["house5"], dressed)
    [on_bare] = build_lods(["house5"], TinyPrior())
    with torch.no_grad():
        assert torch.allclose(on_dressed.vertices(COEFFS[None]), on_bare.vertices(COEFFS[None]))
    assert on_dressed.topology.num_vertices == 5 and dressed.topology.num_vertices == 9 + 5


def test_a_run_writes_its_lods(tmp_path, tiny_config):
    from morph.run.engine import run

    folder = run(tiny_config(tmp_path / "out", "export.lods=[house5]"), progress=False)
    manifest = json.loads((folder / "run.json").read_text())
    assert [entry["name"] for entry in manifest["lods"]] == ["house5"]
    assert is_complete(folder) and (folder / "lods" / "house5.glb").is_file()


def test_a_dressed_runs_lod_is_baked_from_the_bodys_own_field(tmp_path, tiny_config):
    """A field per part (appearance.per_part): the LOD replaces the body, so it reads the body's field, not the cap's."""
    from morph.render.part_field import albedo_field_from_state
    from morph.run.engine import run

    folder = run(tiny_config(tmp_path / "out", "geometry.wear=apron,cap", "export.lods=[house5]"), progress=False)
    record = load_run(folder)
    field = albedo_field_from_state(section_config(record.config, "appearance"), torch.load(folder / "field.pt"))
    assert field.part_names == ("tiny", "apron", "cap")
    [lod] = build_lods(["house5"], rebuild_prior(record))
    main = rebuild_prior(record).vertices(record.coefficients[None])[0]
    with torch.no_grad():
        baked = bake_textures(lod.topology, lod.vertices(record.coefficients[None])[0], field.body,
                              int(record.config.run.texture_resolution), default_plugin("renderer", "torch"),
                              int(record.config.run.texture_padding), frame=normalization(main))
        capped = bake_textures(lod.topology, lod.vertices(record.coefficients[None])[0], field.part("cap"),
                               int(record.config.run.texture_resolution), default_plugin("renderer", "torch"),
                               int(record.config.run.texture_padding), frame=normalization(main))
    written = np.asarray(Image.open(folder / "lods" / "textures" / "house5.albedo.1001.png").convert("RGB"))
    assert np.abs(written.astype(int) - baked[1001].astype(int)).max() <= 1
    assert np.abs(written.astype(int) - capped[1001].astype(int)).mean() > 2  # the cap's field paints other colours
