"""Diffusion weights that are missing or damaged: found out before anything heavy is built, named in one line."""

from __future__ import annotations

import shutil

import pytest

from morph.config import create_plugin
from morph.run import resolve_config
from morph.errors import WeightsNotFoundError
from morph.registry import register_plugin, unregister_plugin
from morph.run.engine import run
from morph.testing.tiny_prior import TinyPrior
from morph_cli.testing import folder_hash, morph, one_line


@pytest.fixture
def tiny_geometry():
    register_plugin("geometry", TinyPrior)
    yield
    unregister_plugin("geometry", TinyPrior.name)


def test_missing_weights_fail_before_the_geometric_prior_is_built(tmp_path, tiny_geometry):
    built = []

    def recording_factory(config, section):
        built.append(section)
        return create_plugin(config, section)

    config = resolve_config(overrides=["geometry.name=tiny", "diffusion.name=sd15", "run.prompt=a house",
                                       f"diffusion.model={tmp_path / 'no-weights'}", f"run.output={tmp_path / 'run'}"])
    with pytest.raises(WeightsNotFoundError, match="diffusion.model=PATH"):
        run(config, progress=False, plugin_factory=recording_factory)
    assert built == [] and not (tmp_path / "run").exists()


def test_a_corrupt_bin_in_a_diffusers_folder_names_the_file(monkeypatch, capsys, tmp_path, tiny_models,
                                                            tiny_geometry):
    folder = shutil.copytree(tiny_models.sd15, tmp_path / "sd15")
    for weights in (folder / "unet").glob("*.safetensors"):
        weights.unlink()
    damaged = folder / "unet" / "diffusion_pytorch_model.bin"
    damaged.write_bytes(b"\x80\x04 this is not a pickle" * 8)
    before = folder_hash(folder)
    code = morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "sd15", "--diffusion-path", folder,
                 "-p", "a house", "-n", "1", "--device", "cpu", "-o", tmp_path / "run")
    err = capsys.readouterr().err
    err = err[err.index("error:"):]  # before it: diffusers' own log lines
    assert code == 1 and "Traceback" not in err
    squashed = "".join(err.split())  # rich may wrap inside a long path
    assert f"({damaged}isdamaged" in squashed and "download it again" in one_line(err)
    assert folder_hash(folder) == before


@pytest.mark.slow  # a fresh interpreter imports diffusers and transformers
def test_transformers_torchvision_notice_is_not_shown_on_every_run():
    import importlib.util
    import subprocess
    import sys

    if importlib.util.find_spec("torchvision") is not None:
        pytest.skip("torchvision is installed: transformers has nothing to warn about")
    code = ("import morph_diffusion.sd15\nfrom diffusers import StableDiffusionPipeline\n"
            "from transformers import CLIPImageProcessor\nprint('imported')")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0 and "imported" in result.stdout, result.stderr
    assert "requires torchvision" not in result.stderr
