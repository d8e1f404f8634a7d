"""sd15, lora and mvdream pass morph's DiffusionPrior conformance suite on the tiny models."""

from __future__ import annotations

import pytest

from morph.testing import DiffusionPriorTests
from morph_diffusion.lora import LoRAPrior
from morph_diffusion.mvdream import MVDreamPrior
from morph_diffusion.sd15 import SD15Prior


class _OnTinyModels(DiffusionPriorTests):
    """The suite with ``config_overrides`` completed by the session's tiny-model paths."""

    config_overrides = {"device": "cpu"}
    tiny_key = ""

    @pytest.fixture(scope="class")
    @classmethod
    def plugin_config(cls, tiny_models):
        return cls.plugin.Config(**{**cls.tiny_overrides(tiny_models), **cls.config_overrides})

    @classmethod
    def tiny_overrides(cls, tiny_models) -> dict:
        return tiny_models.overrides()[cls.tiny_key]


class TestSD15(_OnTinyModels):
    plugin = SD15Prior
    tiny_key = "sd15"


class TestSD15SingleFile(_OnTinyModels):
    plugin = SD15Prior

    @classmethod
    def tiny_overrides(cls, tiny_models) -> dict:
        return {"model": str(tiny_models.sd15_single), "config": str(tiny_models.sd15)}


class TestLoRA(_OnTinyModels):
    plugin = LoRAPrior
    tiny_key = "lora"


class TestMVDream(_OnTinyModels):
    plugin = MVDreamPrior
    tiny_key = "mvdream"
