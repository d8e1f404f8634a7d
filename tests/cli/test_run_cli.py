"""``morph run`` through the CLI: errors with suggestions, Ctrl-C, and real priors on tiny diffusion models."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from morph.hooks import get_plugin_manager, hookimpl
from tests.source_tree import ROOT

RUN_FILES = {"mesh.obj", "mesh.mtl", "mesh.glb", "mesh.usdc", "coefficients.json", "field.pt", "config.yaml",
             "plugins.lock.json", "turntable.png", "run.json", "log.jsonl", "textures/albedo.1001.png", ".morph-folder",
             "textures/orm.1001.png", "textures/roughness.1001.png", "textures/metalness.1001.png"}
SMALL_RUN = ["-n", "2", "--device", "cpu", "schedule.low_resolution=32", "schedule.high_resolution=64",
             "schedule.low_resolution_steps=1", "appearance.log2_table_size=12", "run.texture_resolution=64",
             "run.turntable_resolution=64", "run.preview_every=0"]


@pytest.fixture(scope="session")
def facekit_dir(tmp_path_factory) -> Path:
    """The FaceXModel folder, as the ictface plugin's tests find it (``$MORPH_ICT_FACEKIT`` or ../shared)."""
    from morph_ictface.testing import facekit_folder

    archive = ROOT.parent / "shared" / "data" / "ict-facekit" / "FaceXModel.tar.xz"
    return facekit_folder(archive, lambda: tmp_path_factory.mktemp("ict-facekit"))


def morph(monkeypatch, *args: str) -> int:
    """Run ``morph ARGS`` in this process (as the console script does); returns the exit code."""
    from morph_cli.app import main

    monkeypatch.setattr(sys, "argv", ["morph", *args])
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code or 0


def test_a_typo_in_a_key_gets_a_suggestion(monkeypatch, capsys):
    assert morph(monkeypatch, "run", "-p", "a house", "optim.iteratons=3") == 1
    err = " ".join(capsys.readouterr().err.split())  # rich wraps long lines
    assert "optim.iteratons" in err and "did you mean 'optim.iterations'" in err and "Traceback" not in err


def test_an_existing_run_folder_is_refused_with_the_fix(monkeypatch, capsys, tmp_path, tiny_plugins):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "log.jsonl").write_text("")
    assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house",
                 "-o", str(tmp_path / "run")) == 1
    err = " ".join(capsys.readouterr().err.split())
    # morph did not make it (no marker, no config.yaml): --resume and --overwrite would both be refused
    assert "is a folder morph did not make (it holds log.jsonl)" in err and "--resume" not in err


class _CtrlC:
    @hookimpl
    def morph_on_step(self, step, record):
        raise KeyboardInterrupt


def test_ctrl_c_checkpoints_and_exits_130(monkeypatch, capsys, tmp_path, tiny_plugins):
    plugin = _CtrlC()
    get_plugin_manager().register(plugin)
    try:
        code = morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house",
                     "-o", str(tmp_path / "run"), *SMALL_RUN)
    finally:
        get_plugin_manager().unregister(plugin)
    assert code == 130
    assert (tmp_path / "run" / "checkpoint.pt").is_file()
    assert "--resume" in capsys.readouterr().err
    assert morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house",
                 "-o", str(tmp_path / "run"), "--resume", *SMALL_RUN) == 0
    assert len((tmp_path / "run" / "log.jsonl").read_text().splitlines()) == 2


def test_print_config_shows_the_run_keys(monkeypatch, capsys):
    assert morph(monkeypatch, "run", "--print-config", "-p", "x") == 0
    out = capsys.readouterr().out
    assert "deterministic: auto" in out and "keep_checkpoint: false" in out and "iterations: 7000" in out


# -- end to end with real priors and tiny diffusion models ----------------------------------------

@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    from morph_diffusion.tiny import write_tiny_models

    return write_tiny_models(tmp_path_factory.mktemp("diffusion") / "tiny")


@pytest.fixture(scope="module")
def morph_cache(tmp_path_factory) -> Path:
    existing = os.environ.get("MORPH_CACHE_DIR")
    return Path(existing) if existing else tmp_path_factory.mktemp("morph-cache")


def _files(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}


def _check_operational(folder: Path, prior, expressions: int) -> None:
    """What a technical artist relies on: the prior's polygons and UVs, a valid skinned GLB."""
    from morph.testing.validators import assert_valid_gltf
    from morph.io.gltf import read_glb
    from morph.io.obj import read_obj

    obj = read_obj(folder / "mesh.obj")
    assert obj.polygon_sizes.tolist() == prior.topology.polygon_sizes.tolist()
    assert obj.polygon_vertices.tolist() == prior.topology.polygon_vertices.tolist()
    glb = read_glb(folder / "mesh.glb")
    assert len(glb.primitives) == len(prior.topology.udim_tiles)
    for primitive in glb.primitives:
        if prior.topology.is_rigged:
            assert np.allclose(primitive.weights.sum(axis=1), 1.0, atol=1e-5)
        assert (primitive.targets.shape[0] if primitive.targets is not None else 0) == expressions
    assert len(glb.joint_names) == len(prior.topology.joint_names)
    assert_valid_gltf(folder / "mesh.glb")


@pytest.mark.slow
def test_body_with_sd15(monkeypatch, tmp_path, tiny_models, morph_cache):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(morph_cache))
    folder = tmp_path / "body"
    small = ["geometry.num_shapes=16", "geometry.num_components=8", "camera.num_views=4"]
    assert morph(monkeypatch, "run", "--geom", "body", "--diffusion", "sd15", "--diffusion-path",
                 str(tiny_models.sd15), "-p", "a tall basketball player", "-o", str(folder),
                 *SMALL_RUN, *small) == 0
    assert _files(folder) == RUN_FILES
    from morph.config import create_plugin
    from morph.run.folder import load_run

    record = load_run(folder)
    prior = create_plugin(record.config, "geometry")
    _check_operational(folder, prior, expressions=len(prior.topology.expression_names))
    log = [json.loads(line) for line in (folder / "log.jsonl").read_text().splitlines()]
    assert [r["resolution"] for r in log] == [32, 64] and all(r["grad_norm_cond"] > 0 for r in log)


@pytest.mark.slow
def test_ictface_with_mvdream(monkeypatch, tmp_path, tiny_models, morph_cache, facekit_dir):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(morph_cache))
    folder = tmp_path / "face"
    mvdream = tiny_models.overrides()["mvdream"]
    assert morph(monkeypatch, "run", "--geom", "ictface", "--diffusion", "mvdream", "--diffusion-path",
                 mvdream["model"], f"diffusion.text_encoder={mvdream['text_encoder']}",
                 f"diffusion.unet_config={mvdream['unet_config']}", f"geometry.path={facekit_dir}",
                 "-p", "an old sea captain", "-o", str(folder), *SMALL_RUN) == 0
    from morph.config import create_plugin
    from morph.run.folder import load_run

    record = load_run(folder)
    prior = create_plugin(record.config, "geometry")
    tiles = {f"textures/{kind}.{tile}.png" for tile in prior.topology.udim_tiles
             for kind in ("albedo", "orm", "roughness", "metalness")}
    assert _files(folder) == {name for name in RUN_FILES if not name.startswith("textures/")} | tiles
    assert len(prior.topology.expression_names) > 0
    _check_operational(folder, prior, expressions=len(prior.topology.expression_names))
    assert json.loads((folder / "coefficients.json").read_text())["prior"]["name"] == "ictface"
