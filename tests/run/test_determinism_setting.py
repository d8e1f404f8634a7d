"""``run.deterministic`` as a user types it on the command line."""

from __future__ import annotations

import pytest
import torch

from morph.run import resolve_config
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


def test_deterministic_kernels_without_nan_filling_new_tensors_and_restored_after():
    import torch.utils.deterministic as deterministic

    from morph.run.randomness import deterministic_algorithms

    before = torch.are_deterministic_algorithms_enabled(), deterministic.fill_uninitialized_memory
    with deterministic_algorithms(True):
        assert torch.are_deterministic_algorithms_enabled()
        assert deterministic.fill_uninitialized_memory is False  # no extra write of every new tensor
        assert not torch.isnan(torch.empty(1 << 16)).all()  # torch's NaN fill would make it all NaN
    assert (torch.are_deterministic_algorithms_enabled(), deterministic.fill_uninitialized_memory) == before
