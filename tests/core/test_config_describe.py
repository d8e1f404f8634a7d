"""Every config key has a one-line description that `morph run --print-config --describe` shows."""

from __future__ import annotations

import dataclasses

import pytest
from omegaconf import OmegaConf

from morph.run import resolve_config
from morph.config.describe import describe_yaml, field_descriptions, missing_descriptions
from morph.registry import list_plugins


@pytest.mark.parametrize("kind, name", [(info.kind, info.name) for info in list_plugins()])
def test_every_key_of_every_installed_plugin_is_described(kind, name):
    config = resolve_config(overrides=[f"{kind}.name={name}"])
    assert missing_descriptions(config) == [], "add a comment to these fields in their Config dataclass"


def test_descriptions_come_from_trailing_and_preceding_comments():
    @dataclasses.dataclass
    class Base:
        # the size of a thing,
        # in metres
        size: float = 1.0
        count: int = 3  # how many

    @dataclasses.dataclass
    class Derived(Base):
        colour: str = "red"  # what colour

    assert field_descriptions(Derived) == {"size": "the size of a thing, in metres", "count": "how many",
                                           "colour": "what colour"}
    text = describe_yaml(Derived)
    assert "count: 3  # how many" in text and OmegaConf.create(text) == {"size": 1.0, "count": 3, "colour": "red"}


def test_described_yaml_is_the_same_config(tmp_path):
    config = resolve_config(overrides=["diffusion.name=sd15"])
    text = describe_yaml(config)
    assert "  iterations: 7000  # optimisation steps" in text
    assert "  name: sd15  # the diffusion plugin" in text
    assert OmegaConf.create(text) == config  # comments only: the YAML reads back unchanged
