"""``run.deterministic`` as a user types it on the command line."""

from __future__ import annotations

import pytest
import torch

from morph.config import resolve_config
from morph.errors import ConfigError
from morph.run.randomness import wants_determinism


@pytest.mark.parametrize("typed, cpu, cuda", [("on", True, True), ("off", False, False), ("auto", True, False)])
def test_on_off_from_the_command_line_mean_what_they_say(typed, cpu, cuda):
    # YAML reads a bare `on`/`off` as a boolean: the setting must still mean on/off
    setting = str(resolve_config(overrides=[f"run.deterministic={typed}"]).run.deterministic)
    assert wants_determinism(setting, torch.device("cpu")) is cpu
    assert wants_determinism(setting, torch.device("cuda")) is cuda


def test_an_unknown_setting_names_the_choices():
    with pytest.raises(ConfigError, match="auto, on, off"):
        wants_determinism("sometimes", torch.device("cpu"))
