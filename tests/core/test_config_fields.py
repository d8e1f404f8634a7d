"""One place per key: ranges (and choices) are declared on the config dataclass fields, core and plugin alike."""

from __future__ import annotations

import dataclasses
import enum
import json

import pytest
from omegaconf import OmegaConf

from morph.run import resolve_config
from morph.config.describe import describe_yaml
from morph.config import fields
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


def test_an_enumerated_value_reads_and_writes_as_its_text(tmp_path):
    from morph.config import to_yaml
    from morph.run import section_config
    from morph.run.config import KernelSelection

    config = resolve_config(overrides=["run.kernels=reference", "sds.objective=x0"])
    run = section_config(config, "run")
    assert run.kernels is KernelSelection.reference and run.kernels == "reference" and f"{run.kernels}" == "reference"
    text = to_yaml(config)
    assert "  kernels: reference\n" in text and "  objective: x0\n" in text  # config.yaml as with plain strings
    (tmp_path / "config.yaml").write_text(text)
    again = resolve_config(tmp_path / "config.yaml")
    assert to_yaml(again) == text


@pytest.mark.parametrize("overrides, message", [
    (["run.kernels=fast"], "config key 'run.kernels' in command-line overrides takes one of auto, reference; "
                           "the value given is 'fast'; use e.g. run.kernels=auto"),
    (["renderer.kernel=cuda"], "config key 'renderer.kernel' in command-line overrides takes one of auto, torch, "
                               "numba; the value given is 'cuda'; use e.g. renderer.kernel=auto"),
])
def test_a_wrong_choice_fails_at_resolve_time_naming_the_choices(overrides, message):
    with pytest.raises(ConfigError) as caught:
        resolve_config(overrides=overrides)
    assert str(caught.value) == message


def test_a_wrong_choice_in_a_file_names_the_file(tmp_path):
    (tmp_path / "a.yaml").write_text("sds:\n  objective: x1\n")
    with pytest.raises(ConfigError) as caught:
        resolve_config(tmp_path / "a.yaml")
    assert str(caught.value) == (f"config key 'sds.objective' in config file {tmp_path / 'a.yaml'} takes one of "
                                 f"auto, sds, x0; the value given is 'x1'; use e.g. sds.objective=auto")


def test_describe_shows_the_choices():
    text = describe_yaml(resolve_config(overrides=["diffusion.name=sd15"]))
    assert "(one of: auto, reference)" in next(line for line in text.splitlines() if line.startswith("  kernels:"))
    assert "(one of: fp32, autocast, model)" in next(line for line in text.splitlines()
                                                     if line.startswith("  encoder_precision:"))


#: the two bases of an enumerated setting: Python 3.11's StrEnum (absent on 3.10) and morph's fallback
BASES = {"python-3.10-fallback": fields._StrEnum, **({"stdlib": enum.StrEnum} if hasattr(enum, "StrEnum") else {})}
# built with the functional APIs: a field's type is the class itself, not an annotation string to resolve
CHOICES = {name: base("Choice", {"auto": "auto", "reference": "reference"}) for name, base in BASES.items()}
SECTIONS = {name: dataclasses.make_dataclass("Section", [("kernels", choice, dataclasses.field(default=choice.auto))])
            for name, choice in CHOICES.items()}


@pytest.mark.parametrize("base", sorted(BASES))
def test_enumerated_settings_behave_as_their_text_on_every_python(base):
    """morph supports Python 3.10, whose enum has no StrEnum: its fallback must act as 3.11's does."""
    choice, section = CHOICES[base], SECTIONS[base]
    member = choice.reference
    assert member == "reference" and str(member) == "reference" and f"{member}" == "reference"
    assert "{}".format(member) == "reference" and json.dumps({"k": member}) == '{"k": "reference"}'
    assert hash(member) == hash("reference") and member in ("reference",)
    node = OmegaConf.merge(OmegaConf.structured(section), OmegaConf.create({"kernels": "reference"}))
    assert OmegaConf.to_yaml(node) == "kernels: reference\n"  # config.yaml writes the name, which is the value
    assert OmegaConf.to_object(node).kernels is choice.reference


def test_morph_exports_the_stdlib_strenum_where_python_has_one():
    assert fields.StrEnum is getattr(enum, "StrEnum", fields._StrEnum)
