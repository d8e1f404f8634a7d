"""``morph view RUN`` through the viewer's Python API: what the sliders, menu and save button do."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import MorphError
from morph.io.gltf import read_glb
from morph.run.folder import is_complete, load_run


def _glb_positions(scene) -> np.ndarray:
    """[N', 3] world-frame positions of every primitive of the GLB the clients were sent."""
    contents = _read(scene.glb_bytes)
    return np.concatenate([p.positions_world for p in contents.primitives])


def _read(data: bytes):
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "sent.glb"
        path.write_bytes(data)
        return read_glb(path)


def test_shape_sliders_are_named_like_edit_clamped_to_the_box_and_reshape_the_mesh(server, runs, tiny_prior):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "a", components=3)
    lower, upper = tiny_prior.bounds
    assert list(view.shape_sliders) == ["pc1", "pc2", "pc3"]  # the first N of K = 4
    np.testing.assert_allclose([(s.min, s.max) for s in view.shape_sliders.values()],
                               torch.stack([lower[:3], upper[:3]], dim=1).numpy())
    before = _glb_positions(view.scene)
    assert view.set_coefficient("pc1", 99.0) == pytest.approx(float(upper[0]))  # clamped, as `morph edit` does
    coefficients = torch.tensor([float(upper[0]), -0.3, 0.2, 0.1])
    expected = tiny_prior.vertices(coefficients[None])[0].numpy()
    np.testing.assert_allclose(view.scene.served_vertices, expected, atol=1e-5)
    assert np.abs(_glb_positions(view.scene) - before).max() > 0.05  # the textured mesh moved too
    np.testing.assert_allclose(view.scene.joints_world, tiny_prior.joints(coefficients[None])[0].numpy(), atol=1e-5)
    with pytest.raises(MorphError, match="pc4"):
        view.set_coefficient("pc4", 0.0)  # not among the first 3


def test_display_toggles_and_the_skeleton_follow_the_controls(server, runs, tiny_prior):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    assert view.scene.mode == "albedo" and view.scene._glb.visible and not view.scene._shaded.visible
    view.display.value = "wireframe"
    assert view.scene._wire.visible and not view.scene._glb.visible and not view.scene._shaded.visible
    view.display.value = "textureless"
    assert view.scene._shaded.visible and not view.scene._wire.visible
    view.skeleton.value = True
    bones = np.asarray(view.scene._bones.points)  # one segment per joint with a parent: 9 of 10
    assert bones.shape == (9, 2, 3)
    view.set_coefficient("pc1", 2.0)
    moved = np.asarray(view.scene._bones.points)
    assert np.abs(moved - bones).max() > 0.01  # the skeleton follows the shape


def test_expression_sliders_add_the_priors_targets(server, runs, tiny_prior):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    assert list(view.expression_sliders) == ["jawOpen", "roofUp"]
    neutral = view.scene.served_vertices.copy()
    view.set_expression("roofUp", 1.0)
    moved = view.scene.served_vertices - neutral
    np.testing.assert_allclose(moved, tiny_prior.topology.expression_deltas[1].numpy(), atol=1e-6)


def test_texture_menu_lists_other_complete_runs_of_the_prior_and_swaps_live(server, runs):
    from morph.view.run_view import THIS_RUN, RunView

    view = RunView(server, runs / "a")
    assert view.texture_menu.options == (THIS_RUN, "b")  # not itself, not the unfinished one
    own = _read(view.scene.glb_bytes).primitives[0].base_color_png
    view.set_texture_source("b")
    swapped = _read(view.scene.glb_bytes).primitives[0].base_color_png
    from morph.export import encode_png

    assert swapped != own
    assert swapped == encode_png(load_run(runs / "b").textures[1001])


def test_save_as_writes_a_new_complete_run_with_the_shape_and_textures_shown(server, runs, tmp_path):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    view.set_coefficient("pc2", 1.2)
    view.set_texture_source("b")
    view.save_path.value = str(tmp_path / "edited")
    view.save_button.value = True  # what a click sends; the viewer reports in its status line
    assert "Saved" in view.status.content, view.status.content
    saved = load_run(tmp_path / "edited")
    assert is_complete(tmp_path / "edited")
    np.testing.assert_allclose(saved.coefficients.numpy(), [0.5, 1.2, 0.2, 0.1], atol=1e-6)
    np.testing.assert_array_equal(saved.textures[1002], load_run(runs / "b").textures[1002])
    with pytest.raises(MorphError, match="exists"):
        view.save(tmp_path / "edited")  # never over an existing folder


def test_an_incomplete_run_opens_read_only_with_a_notice(server, runs):
    from morph.view.run_view import RunView

    view = RunView(server, runs / "unfinished")
    assert view.read_only and "run.json" in view.notice.content
    assert view.save_button.disabled and all(s.disabled for s in view.shape_sliders.values())
    with pytest.raises(MorphError, match="incomplete"):
        view.save(runs / "never")
    assert not (runs / "never").exists()


def test_a_run_without_a_shape_yet_shows_a_notice_not_a_traceback(server, tmp_path):
    from morph.view.launch import open_path

    (tmp_path / "starting").mkdir()
    (tmp_path / "starting" / "config.yaml").write_text("run: {prompt: a house}\n")
    notice = open_path(server, tmp_path / "starting")
    assert "incomplete" in notice.content
    with pytest.raises(MorphError, match="neither a morph run folder nor a batch folder"):
        open_path(server, tmp_path)


def test_the_viewer_sends_the_runs_orm_texture_as_the_materials_occlusion_and_metallic_roughness(server, runs):
    import pygltflib

    from morph.view.run_view import RunView

    view = RunView(server, runs / "a")
    gltf = pygltflib.GLTF2().load_from_bytes(view.scene.glb_bytes)
    record = load_run(runs / "a")
    assert set(record.orm) == set(record.textures)
    for material in gltf.materials:  # three.js's GLTFLoader: aoMap, roughnessMap, metalnessMap
        orm = material.pbrMetallicRoughness.metallicRoughnessTexture
        assert orm is not None and material.occlusionTexture.index == orm.index
        assert gltf.images[gltf.textures[orm.index].source].name == f"orm.{material.name[5:]}"


def test_a_level_of_detail_replaces_the_full_mesh_refitted_to_the_sliders(server, tiny_prior, tmp_path):
    from morph.layers.lod import build_lods
    from morph.testing.tiny_layers import registered_tiny_layers
    from morph.view.run_view import FULL_MESH, RunView
    from tests.run.test_lods import COEFFS, _write

    with registered_tiny_layers(tmp_path / "assets", proxies=True):
        _write(tmp_path / "run", lods=("house5",))
        view = RunView(server, tmp_path / "run", components=2)
        assert list(view.lod_menu.options) == [FULL_MESH, "house5"] and view.lod is None
        view.set_lod("house5")
        [lod] = build_lods(["house5"], tiny_prior)
        shown, scene = view._lods["house5"][1], view.scene
        assert view.lod == "house5" and shown.visible and not scene.visible
        assert not scene.pieces[0].glb.visible and shown.pieces[0].glb.visible
        np.testing.assert_allclose(shown.served_vertices, lod.vertices(COEFFS[None])[0].numpy(), atol=1e-6)
        # its own baked albedo, not the full mesh's: the GLB sent carries the LOD's texture file
        sent = _read(shown.glb_bytes).primitives[0].base_color_png
        assert sent == (tmp_path / "run" / "lods" / "textures" / "house5.albedo.1001.png").read_bytes()
        view.set_coefficient("pc1", 1.5)  # the sliders refit the LOD
        moved = COEFFS.clone()
        moved[0] = 1.5
        np.testing.assert_allclose(shown.served_vertices, lod.vertices(moved[None])[0].numpy(), atol=1e-6)
        view.set_expression("roofUp", 1.0)  # its expressions: the apex follows vertex 8 by half its 3 cm
        assert float(shown.served_vertices[4, 2] - lod.vertices(moved[None])[0, 4, 2]) == pytest.approx(0.015, abs=1e-5)
        view.set_lod(FULL_MESH)
        assert scene.visible and not shown.visible and view.lod is None
        with pytest.raises(MorphError, match="not a level of detail.*'full mesh', 'house5'"):
            view.set_lod("proxy741")
        view.close()
