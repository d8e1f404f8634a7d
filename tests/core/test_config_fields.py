"""One place per key: ranges (and choices) are declared on the config dataclass fields, core and plugin alike."""

from __future__ import annotations

import dataclasses

import pytest

from morph.config import resolve_config
from morph.config.describe import describe_yaml
from morph.config.fields import setting, value_range
from morph.errors import ConfigError
from morph.run.config import RunConfig
from morph.testing.tiny_prior import TinyPrior, registered_tiny_prior


class RangedPrior(TinyPrior):
    name = "tiny-ranged"

    @dataclasses.dataclass
    class Config:
        seed: int = setting(0, low=0, high=5)  # seeds the two random components


def test_a_plugin_declares_a_range_that_resolve_checks():
    with registered_tiny_prior(RangedPrior):
        resolve_config(overrides=["geometry.name=tiny-ranged", "geometry.seed=5"])  # the bound itself is allowed
        with pytest.raises(ConfigError) as caught:
            resolve_config(overrides=["geometry.name=tiny-ranged", "geometry.seed=9"])
    assert str(caught.value) == ("geometry.seed=9 is out of range: it must be from 0 to 5; "
                                 "set it with e.g. geometry.seed=0")


def test_the_same_key_without_a_declared_range_is_not_checked():
    with registered_tiny_prior():
        assert resolve_config(overrides=["geometry.name=tiny", "geometry.seed=9"]).geometry.seed == 9


def test_core_ranges_live_on_their_fields():
    fields = {f.name: f for f in dataclasses.fields(RunConfig)}
    assert value_range(fields["turntable_resolution"]).words() == "from 8 to 2048"
    assert value_range(fields["preview_every"]).words() == "at least 0"
    assert value_range(fields["seed"]) is None
    assert RunConfig().turntable_resolution == 256  # setting() keeps the default


def test_describe_shows_the_range():
    text = describe_yaml(resolve_config())
    assert "  iterations: 7000  # optimisation steps (range: at least 1)" in text
    assert "  num_views: 4  # views rendered per step (4 for MVDream; more is slower) (range: from 1 to 64)" in text
    with registered_tiny_prior(RangedPrior):
        assert "seed: 0  # seeds the two random components (range: from 0 to 5)" in describe_yaml(RangedPrior.Config)
