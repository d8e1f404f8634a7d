"""The contract every plugin kind shares; the four conformance suites build on it.

A subclass sets ``plugin`` (the class) and optionally ``config_overrides`` (Config field values).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import pytest

from ..errors import WeightsNotFoundError
from ..protocols import API_VERSION

__all__ = ["PluginContractTests", "WEIGHTS_MISSING"]

#: the skip message of a suite whose plugin cannot find its weights (``morph check-plugin`` counts them)
WEIGHTS_MISSING = "weights not available"


class PluginContractTests:
    """Class attributes, a typed ``Config`` with defaults that omegaconf can merge into."""

    plugin: ClassVar[type]
    config_overrides: ClassVar[dict[str, Any]] = {}

    @pytest.fixture(scope="class")
    @classmethod
    def plugin_config(cls) -> Any:
        """The plugin's Config with ``config_overrides``; override for values known at test time."""
        return cls.plugin.Config(**cls.config_overrides)

    @classmethod
    def construct(cls, config: Any) -> Any:
        """The plugin built from ``config``; the suite is skipped when its weights are missing."""
        try:
            return cls.plugin(config)
        except WeightsNotFoundError as exc:
            pytest.skip(f"{cls.plugin.__name__}: {WEIGHTS_MISSING} ({exc})")

    def test_class_attributes(self) -> None:
        cls = self.plugin
        assert isinstance(cls.name, str) and cls.name and not any(c.isspace() for c in cls.name), \
            f"name {cls.name!r} must be a non-empty word (it is typed as --geom NAME etc.)"
        assert cls.api_version == API_VERSION, f"api_version {cls.api_version} != morph's {API_VERSION}"
        assert isinstance(cls.description, str) and cls.description.strip(), "plugin needs a description"
        assert dataclasses.is_dataclass(cls.Config), "Config must be a dataclass of typed defaults"
        for config_field in dataclasses.fields(cls.Config):
            assert config_field.default is not dataclasses.MISSING or \
                config_field.default_factory is not dataclasses.MISSING, \
                f"Config.{config_field.name} needs a default"

    def test_config_defaults_are_omegaconf_compatible(self) -> None:
        from omegaconf import OmegaConf

        merged = OmegaConf.merge(OmegaConf.structured(self.plugin.Config), self.config_overrides)
        assert set(OmegaConf.to_container(merged)) == {f.name for f in dataclasses.fields(self.plugin.Config)}
