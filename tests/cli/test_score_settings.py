"""``morph score --set``: the metric and renderer are configured through resolve_config, like every command."""

from __future__ import annotations

import pytest

from morph.config import plugin_config
from morph.errors import ConfigError
from morph_cli.commands.score import score_config


def test_set_values_and_model_reach_the_plugin_configs():
    config = score_config("mvclip", "torch", model="/models/clip: b", settings=["metric.num_threads=2",
                                                                              "renderer.kernel=torch"])
    metric = plugin_config(config, "metric")
    assert metric.num_threads == 2 and metric.model == "/models/clip: b"  # text stays literal
    assert plugin_config(config, "renderer").kernel == "torch"
    assert "geometry" not in config and "diffusion" not in config  # score imports neither


@pytest.mark.parametrize("item, message", [
    ("geometry.seed=1", "--set 'geometry.seed=1': morph score configures only the metric and renderer sections"),
    ("num_threads=2", "--set 'num_threads=2' is not SECTION.KEY=VALUE (e.g. metric.num_threads=2)"),
    ("metric.num_thread=2", "unknown config key 'metric.num_thread' in command-line overrides; did you mean "
                            "'metric.num_threads'? (see `morph run --print-config` for every key)"),
    ("renderer.kernel=cuda", "config key 'renderer.kernel' in command-line overrides takes one of auto, torch, numba; "
                             "the value given is 'cuda'; use e.g. renderer.kernel=auto"),
])
def test_a_bad_setting_is_one_line_naming_it(item, message):
    with pytest.raises(ConfigError) as caught:
        score_config("mvclip", "torch", settings=[item])
    assert str(caught.value) == message
