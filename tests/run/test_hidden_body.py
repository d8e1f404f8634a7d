"""``export.hidden_body``: whether the exported body keeps the polygons its layers hide.

The tiny house wears the cap (morph.testing.tiny_layers), which hides its four roof triangles, the whole of UDIM
tile 1002; ``geometry.delete_hidden`` (default true) drops them from what the run draws and optimises, and
``export.hidden_body`` says whether the files lack them (``delete``, the default) or hold them (``keep``).
"""

from __future__ import annotations

import json

import numpy as np
import pygltflib
import pytest
import torch

from morph.errors import ConfigError
from morph.testing.tiny_layers import registered_tiny_layers
from morph.testing.tiny_prior import TinyPrior
from morph.testing.validators import assert_valid_gltf
from tests.animation.test_animate import _motion_glb
from tests.cli.helpers import morph

SMALL_RUN = ["--device", "cpu", "schedule.low_resolution=32", "schedule.high_resolution=32",
             "appearance.log2_table_size=10", "run.texture_resolution=32", "run.turntable_resolution=32",
             "run.preview_every=0", "diffusion.num_views=4"]
#: three steps at high learning rates: a field whose colour varies over the roof (one step leaves it ~constant)
VARIED_FIELD = ["-n", "3", "optim.lr_encoding=1", "optim.lr_mlp=0.1"]


def _glb_triangles(path) -> dict[str, int]:
    """mesh name -> render triangles of ``path``'s meshes (one mesh per part of a dressed body)."""
    gltf = pygltflib.GLTF2.load_binary(str(path))
    return {mesh.name: sum(gltf.accessors[p.indices].count // 3 for p in mesh.primitives) for mesh in gltf.meshes}


def _body_triangles(topology) -> int:
    """Render triangles of the body's part (tile_names' prior name) of a dressed ``topology``."""
    uvs = topology.uvs[topology.triangle_uvs].mean(dim=1)
    tiles = 1001 + torch.floor(uvs[:, 0]).long() + 10 * torch.floor(uvs[:, 1]).long()
    body_tiles = [tile for tile, name in topology.tile_names.items() if name == "tiny"]
    return int(torch.isin(tiles, torch.tensor(body_tiles)).sum())


@pytest.fixture(scope="module")
def layers(tmp_path_factory):
    with registered_tiny_layers(tmp_path_factory.mktemp("layers")) as catalogue:
        yield catalogue


def _config(*overrides):
    from morph.run import resolve_config

    return resolve_config(overrides=["geometry.name=tiny", "diffusion.name=fake", "geometry.wear=[cap]", *overrides])


def _dressed(config):
    from morph.config import create_plugin
    from morph.run.wear import dress_for_run

    return dress_for_run(create_plugin(config, "geometry"), config, "")


@pytest.fixture
def keep_run(tmp_path, layers, monkeypatch):
    """A three-step dressed run with export.hidden_body=keep (geometry.delete_hidden at its default, true)."""
    folder = tmp_path / "run"
    assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house", "--wear", "cap",
                 "export.hidden_body=keep", "-o", folder, *SMALL_RUN, *VARIED_FIELD) == 0
    return folder


def test_delete_default_exports_fewer_body_triangles_than_keep(tmp_path, layers):
    from morph.run.writer import write_run_outputs

    bare = TinyPrior().topology.num_triangles
    counts = {}
    for setting in ("delete", "keep"):
        config = _config(f"export.hidden_body={setting}")
        prior = _dressed(config)
        coefficients = torch.zeros(int(prior.num_coefficients))
        folder = write_run_outputs(tmp_path / setting, prior, coefficients, coefficients, None, config=config)
        counts[setting] = _glb_triangles(folder / "mesh.glb")["tiny"]
        assert json.loads((folder / "run.json").read_text())["export"]["hidden_body"] == setting
    drawn = _body_triangles(_dressed(_config()).topology)  # what the run draws: the roof hidden
    assert counts == {"delete": drawn, "keep": bare} and drawn < bare


def test_a_keep_run_exports_and_bakes_the_hidden_roof_as_do_edit_and_animate(keep_run, tmp_path, monkeypatch):
    from morph.render.cameras import normalization, normalize_vertices
    from morph.render.part_field import albedo_field_from_state
    from morph.run.folder import load_run, rebuild_prior
    from morph.run.resolve import section_config
    from morph.run.wear import export_view

    bare = TinyPrior().topology
    assert _glb_triangles(keep_run / "mesh.glb")["tiny"] == bare.num_triangles
    assert_valid_gltf(keep_run / "mesh.glb")
    manifest = json.loads((keep_run / "run.json").read_text())
    assert manifest["export"] == {"rest_pose": "A", "hidden_body": "keep"}
    for kind in ("albedo", "orm"):  # the roof's tile, hidden from the run's renders, is baked for the files
        assert (keep_run / "textures" / f"{kind}.1002.png").is_file()

    record = load_run(keep_run)
    drawn = rebuild_prior(record)
    assert drawn.topology.udim_tiles == [1001, 1003]  # the run drew (and optimised) without the roof
    exported = export_view(drawn, record.config).topology
    # each roof triangle's texel at its UV centroid holds the field's colour at that texel's centre on the roof
    roof = [f for f in range(exported.num_triangles) if int(exported.triangle_polygon[f]) < bare.polygon_sizes.numel()
            and float(exported.uvs[exported.triangle_uvs[f]].mean(dim=0)[0]) >= 1.0]  # the body's, in tile 1002
    assert len(roof) == 4
    texture = record.textures[1002]
    side = texture.shape[0]
    corners_uv = exported.uvs[exported.triangle_uvs[roof]].double() - torch.tensor([1.0, 0.0], dtype=torch.float64)
    column, row = (corners_uv.mean(dim=1)[:, 0] * side).long(), ((1 - corners_uv.mean(dim=1)[:, 1]) * side).long()
    centre = torch.stack([(column + 0.5) / side, 1 - (row + 0.5) / side], dim=1)  # [4, 2] uv of each texel centre
    # barycentrics of the texel centres in their triangles' UVs carry them onto the roof in 3D
    edges = torch.stack([corners_uv[:, 1] - corners_uv[:, 0], corners_uv[:, 2] - corners_uv[:, 0]], dim=2)
    weights = torch.linalg.solve(edges, (centre - corners_uv[:, 0])[..., None])[..., 0]
    bary = torch.cat([1 - weights.sum(dim=1, keepdim=True), weights], dim=1)
    # the roof is the body's: a field per part (appearance.per_part) colours it with the body's field (part 0)
    field = albedo_field_from_state(section_config(record.config, "appearance"), torch.load(keep_run / "field.pt"))
    with torch.no_grad():
        verts = drawn.vertices(record.coefficients[None])[0].double()
        points = (bary[..., None] * verts[exported.triangles[roof]]).sum(dim=1)
        expected = field.eval()(normalize_vertices(points.float(), *normalization(verts.float()))).numpy() * 255
    assert np.ptp(expected, axis=0).max() > 10  # the field varies over the roof: a constant bake would not pass
    texels = texture[row.numpy(), column.numpy()].astype(float)
    np.testing.assert_allclose(texels, expected, atol=3)

    assert morph(monkeypatch, "edit", keep_run, "--set", "pc1=1.5", "-o", tmp_path / "edit") == 0
    assert _glb_triangles(tmp_path / "edit" / "mesh.glb")["tiny"] == bare.num_triangles
    assert json.loads((tmp_path / "edit" / "run.json").read_text())["export"]["hidden_body"] == "keep"
    # morph animate writes what the run's files hold
    _motion_glb(keep_run, tmp_path / "walk.glb", frames=3)
    assert morph(monkeypatch, "animate", keep_run, tmp_path / "walk.glb", "-o", tmp_path / "anim", "--size", "16") == 0
    assert _glb_triangles(tmp_path / "anim" / "mesh.glb")["tiny"] == bare.num_triangles


def test_a_bare_prior_is_exported_as_it_is():
    from morph.run import resolve_config
    from morph.run.wear import export_view

    prior = TinyPrior()
    config = resolve_config(overrides=["geometry.name=tiny", "diffusion.name=fake", "export.hidden_body=keep"])
    assert export_view(prior, config) is prior


def test_a_bad_value_names_the_choices():
    from omegaconf import OmegaConf

    from morph.run.wear import hidden_body_setting

    with pytest.raises(ConfigError, match=r"export\.hidden_body.*delete, keep.*'kep'"):
        _config("export.hidden_body=kep")
    with pytest.raises(ConfigError, match=r"'kep'.*delete, keep"):  # a recorded config.yaml, edited by hand
        hidden_body_setting(OmegaConf.create({"export": {"hidden_body": "kep"}}))
    assert hidden_body_setting(OmegaConf.create({"export": {}})) == "delete"  # a run older than the key
