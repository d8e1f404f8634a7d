"""Layered configuration: defaults < plugin Config < file (extends) < dotlist; errors with suggestions."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from morph.config import plugin_config
from morph.run import resolve_config
from morph.errors import ConfigError, PluginNotFoundError


def test_defaults_are_the_thesis_recipe():
    config = resolve_config()
    assert config.geometry.name == "body" and config.diffusion.name == "mvdream"
    assert config.renderer.name == "torch"
    assert config.optim.iterations == 7000 and config.sds.cfg_scale == 10.0
    assert list(config.optim.betas) == [0.9, 0.99] and config.optim.eps == 1e-15
    assert config.schedule.low_resolution == 64 and config.schedule.low_resolution_steps == 500
    assert config.camera.num_views == 4


def test_plugin_config_layer_follows_the_selected_plugin():
    config = resolve_config(plugins={"geometry": "example"})
    assert config.geometry.rings == 12
    typed = plugin_config(config, "geometry")
    assert type(typed).__qualname__ == "CapsulePrior.Config" and typed.segments == 16


def test_file_extends_and_dotlist_order(tmp_path):
    (tmp_path / "base.yaml").write_text("optim:\n  iterations: 100\nsds:\n  cfg_scale: 5.0\n")
    (tmp_path / "run.yaml").write_text("extends: base.yaml\nsds:\n  cfg_scale: 7.5\ngeometry:\n  name: example\n")
    config = resolve_config(tmp_path / "run.yaml", ["optim.iterations=3"])
    assert config.optim.iterations == 3  # dotlist beats the file
    assert config.sds.cfg_scale == 7.5  # the file beats what it extends
    assert config.geometry.name == "example" and config.geometry.rings == 12


def test_shorthand_sits_between_file_and_dotlist(tmp_path):
    (tmp_path / "run.yaml").write_text("geometry:\n  name: body\n")
    assert resolve_config(tmp_path / "run.yaml", plugins={"geometry": "example"}).geometry.name == "example"


def test_typo_in_key_suggests_the_right_one():
    with pytest.raises(ConfigError) as info:
        resolve_config(overrides=["sds.cfg_scal=3"])
    assert "'sds.cfg_scal'" in str(info.value) and "did you mean 'sds.cfg_scale'" in str(info.value)


def test_typo_in_plugin_key_suggests(tmp_path):
    with pytest.raises(ConfigError, match="did you mean 'geometry.rings'"):
        resolve_config(overrides=["geometry.name=example", "geometry.ringz=3"])


def test_wrong_type_fails_with_key():
    with pytest.raises(ConfigError, match="optim.iterations"):
        resolve_config(overrides=["optim.iterations=many"])


def test_unknown_plugin_fails_before_loading_anything():
    with pytest.raises(PluginNotFoundError, match="Did you mean 'example'"):
        resolve_config(plugins={"geometry": "exampel"})


def test_bad_override_syntax():
    with pytest.raises(ConfigError, match="KEY=VALUE"):
        resolve_config(overrides=["optim.iterations"])


def test_missing_file_and_extends_cycle(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_config(tmp_path / "nope.yaml")
    (tmp_path / "a.yaml").write_text("extends: b.yaml\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\n")
    with pytest.raises(ConfigError, match="cycle"):
        resolve_config(tmp_path / "a.yaml")


def test_resolved_config_round_trips_through_yaml(tmp_path):
    config = resolve_config(overrides=["geometry.name=example", "run.prompt='a: colon'"])
    path = tmp_path / "config.yaml"
    path.write_text(OmegaConf.to_yaml(config))
    again = resolve_config(path)
    assert OmegaConf.to_container(again) == OmegaConf.to_container(config)
