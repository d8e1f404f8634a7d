"""Typed config at the point of use: ``section_config`` gives each section as its dataclass."""

from __future__ import annotations

from omegaconf import OmegaConf

from morph.run import resolve_config, section_config
from morph.run.config import OptimConfig, RunConfig


def test_sections_come_back_as_their_dataclasses_with_typed_values():
    config = resolve_config(overrides=["diffusion.name=sd15", "optim.iterations=5", "run.preview_every=7"])
    optim, run = section_config(config, "optim"), section_config(config, "run")
    assert isinstance(optim, OptimConfig) and optim.iterations == 5 and type(optim.iterations) is int
    assert isinstance(run, RunConfig) and run.preview_every == 7 and optim.betas == [0.9, 0.99]
    diffusion = section_config(config, "diffusion")  # a plugin section: the plugin's own Config
    assert type(diffusion).__qualname__ == "SD15Prior.Config" and not hasattr(diffusion, "name")


def test_a_config_read_back_from_yaml_is_typed_too(tmp_path):
    """A run folder's config.yaml has lost its schema; values are typed again from the dataclass."""
    path = tmp_path / "config.yaml"
    path.write_text(OmegaConf.to_yaml(resolve_config(overrides=["diffusion.name=sd15", "optim.iterations=9"])))
    optim = section_config(OmegaConf.load(path), "optim")
    assert isinstance(optim, OptimConfig) and optim.iterations == 9
