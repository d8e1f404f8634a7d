"""`morph dev tiny-models` and the entry points of the three priors."""

from __future__ import annotations

import json

from morph.protocols import DiffusionPrior
from morph.registry import get_plugin_class
from morph_cli.testing import run_cli


def test_entry_points_name_the_three_priors() -> None:
    for name, cls_name in (("sd15", "SD15Prior"), ("lora", "LoRAPrior"), ("mvdream", "MVDreamPrior")):
        cls = get_plugin_class("diffusion", name)
        assert cls.__name__ == cls_name and cls.name == name
        assert {"model", "device", "dtype"} <= set(cls.Config.__dataclass_fields__)


def test_dev_tiny_models_writes_a_loadable_folder(tmp_path) -> None:
    result = run_cli("dev", "tiny-models", tmp_path / "tiny", "--json")
    assert result.exit_code == 0, result.output
    overrides = json.loads(result.output)
    assert set(overrides) == {"sd15", "lora", "mvdream"}
    cls = get_plugin_class("diffusion", "mvdream")
    prior = cls(cls.Config(**overrides["mvdream"], device="cpu"))
    assert isinstance(prior, DiffusionPrior) and prior.num_views == 4 and prior.resolution == 64


def test_dev_tiny_models_refuses_to_overwrite(tmp_path) -> None:
    (tmp_path / "tiny").mkdir()
    result = run_cli("dev", "tiny-models", tmp_path / "tiny")
    assert result.exit_code != 0 and "--overwrite" in str(result.exception)
