"""`morph run` needs only the plugins it uses: no metric plugin installed, MORPH_PLUGINS restricted.

The config schema is built only for the sections whose plugins are selected; the metric section
(only scoring uses it) is left out when no metric plugin is installed, instead of failing with
"no metric plugin named 'mvclip'".
"""

from __future__ import annotations

import os

import pytest
from omegaconf import OmegaConf

from morph.config import create_plugin
from morph.run import resolve_config
from morph.errors import PluginNotFoundError
from tests.core.distributions import morph_without

ONLY = {"MORPH_PLUGINS": "body,torch,sd15"}


def test_print_config_with_three_plugins_has_no_metric_section(monkeypatch):
    monkeypatch.setenv("MORPH_PLUGINS", ONLY["MORPH_PLUGINS"])
    config = resolve_config(overrides=["diffusion.name=sd15"])
    assert {"geometry", "renderer", "diffusion"} <= set(config) and "metric" not in config
    with pytest.raises(PluginNotFoundError, match="no metric section.*MORPH_PLUGINS"):
        create_plugin(config, "metric")  # what scoring would need, with the reason it is missing
    with pytest.raises(PluginNotFoundError, match="MORPH_PLUGINS"):
        resolve_config(overrides=["diffusion.name=sd15", "metric.model=/clip"])  # asked for: an error


def test_the_metric_section_is_there_when_its_plugin_is():
    assert resolve_config(overrides=["diffusion.name=sd15"]).metric.name == "mvclip"


@pytest.mark.slow  # the body prior of 16 shapes is built on a cold cache (~1 min); ~15 s warm
def test_a_run_without_any_metric_plugin_installed(tmp_path, tmp_path_factory):
    from morph_diffusion.tiny import write_tiny_models

    models = write_tiny_models(tmp_path / "tiny")
    folder = tmp_path / "run"
    cache = os.environ.get("MORPH_CACHE_DIR") or str(tmp_path_factory.mktemp("morph-cache"))
    result = morph_without(
        "morph-metrics", "morph_metrics",
        "run", "--geom", "body", "--diffusion", "sd15", "--diffusion-path", str(models.sd15),
        "-p", "a tall basketball player", "-o", str(folder), "-n", "2", "--device", "cpu",
        "schedule.low_resolution=32", "schedule.high_resolution=32", "appearance.log2_table_size=12",
        "run.texture_resolution=32", "run.turntable_resolution=32", "run.preview_every=0",
        "geometry.num_shapes=16", "geometry.num_components=8", "camera.num_views=4",
        env={**ONLY, "MORPH_CACHE_DIR": cache})
    assert result.returncode == 0, result.stderr[-3000:]
    assert (folder / "mesh.obj").is_file() and (folder / "mesh.glb").is_file()
    assert "metric" not in OmegaConf.load(folder / "config.yaml")
