"""``morph run --wear``: a dressed tiny run end to end (one texture set per tile, the worn layers in run.json),
and ``morph edit`` of it rebuilding the same dressed prior from the run's record."""

from __future__ import annotations

import json

import pytest
import yaml

from morph.testing.tiny_layers import registered_tiny_layers
from tests.animation.test_animate import _motion_glb
from tests.cli.helpers import morph

SMALL_RUN = ["-n", "1", "--device", "cpu", "schedule.low_resolution=32", "schedule.high_resolution=32",
             "appearance.log2_table_size=10", "run.texture_resolution=16", "run.turntable_resolution=32",
             "run.preview_every=0", "diffusion.num_views=4"]


def test_a_dressed_run_bakes_every_layer_and_records_what_auto_chose(monkeypatch, tmp_path, tiny_plugins):
    with registered_tiny_layers(tmp_path / "layers"):
        assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a small house in a hat",
                     "--wear", "auto", "-o", tmp_path / "run", *SMALL_RUN) == 0
        run = tmp_path / "run"
        manifest = json.loads((run / "run.json").read_text())
        assert manifest["wear"] == ["apron", "cap"]  # auto's choice: a suit always, the cap for "hat"
        # config.yaml keeps what was asked
        assert yaml.safe_load((run / "config.yaml").read_text())["geometry"]["wear"] == ["auto"]
        # the roof's tile is hidden by the cap; each layer has its own tile after the prior's 1002
        for kind in ("albedo", "orm", "roughness", "metalness"):
            assert sorted(p.name for p in (run / "textures").glob(f"{kind}.*.png")) == \
                [f"{kind}.{tile}.png" for tile in (1001, 1003, 1004)]
        assert morph(monkeypatch, "edit", run, "--set", "pc1=1.5", "-o", tmp_path / "edit") == 0
        edited = json.loads((tmp_path / "edit" / "run.json").read_text())
        assert edited["wear"] == ["apron", "cap"]
        assert (tmp_path / "edit" / "textures" / "albedo.1004.png").is_file()
        # morph animate poses the dressed mesh: the layers' skin comes from the rebuilt dressed prior
        _motion_glb(run, tmp_path / "walk.glb")
        assert morph(monkeypatch, "animate", run, tmp_path / "walk.glb", "-o", tmp_path / "anim", "--size", "32") == 0
        import pygltflib

        animated = pygltflib.GLTF2.load_binary(str(next((tmp_path / "anim").glob("*.glb"))))
        # every vertex of body and layers is written (one mesh or one per part), and the clip drives the skin
        assert sum(animated.accessors[p.attributes.POSITION].count for m in animated.meshes for p in m.primitives) >= 18
        assert animated.animations and animated.skins


def test_wear_errors_come_before_any_work(monkeypatch, capsys, tmp_path, tiny_plugins):
    with registered_tiny_layers(tmp_path / "layers"):
        assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house",
                     "--wear", "apron,capp", "-o", tmp_path / "run", *SMALL_RUN) == 1
    err = " ".join(capsys.readouterr().err.split())
    assert "'capp'" in err and "did you mean 'cap'" in err and "Traceback" not in err
    assert not (tmp_path / "run" / "mesh.glb").exists()


@pytest.mark.parametrize("given, expected", [("geometry.wear=apron,cap", ["apron", "cap"]),
                                             ("geometry.wear=[cap]", ["cap"]), ("geometry.wear=", [])])
def test_geometry_wear_takes_a_list_or_comma_separated_names(given, expected, tiny_plugins):
    from morph.layers import wear_settings
    from morph.run import resolve_config

    config = resolve_config(overrides=["geometry.name=tiny", "diffusion.name=fake", given])
    assert wear_settings(config).wear == expected
    assert resolve_config(overrides=["geometry.name=tiny", "diffusion.name=fake"]).geometry.wear == []
