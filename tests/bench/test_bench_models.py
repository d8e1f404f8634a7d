"""The bench asks the plugins for its tiny models (hook ``morph_bench_models``), naming no plugin's files."""

from __future__ import annotations

import pytest

from morph.bench.models import bench_model, bench_models
from morph.hooks import get_plugin_manager


@pytest.mark.slow  # writes the tiny models (~5 s)
def test_the_diffusion_plugin_declares_the_tiny_models_the_bench_runs(tmp_path):
    models = bench_models(tmp_path / "models")
    assert {"sd15", "lora", "mvdream"} <= set(models)
    sd15 = models["sd15"]["diffusion.model"]
    assert (tmp_path / "models" / "diffusion" / "sd15" / "unet" / "config.json").is_file()
    assert sd15 == str(tmp_path / "models" / "diffusion" / "sd15")
    assert set(models["mvdream"]) == {"diffusion.model", "diffusion.text_encoder", "diffusion.unet_config"}


@pytest.mark.slow  # writes the tiny models twice
def test_a_model_no_plugin_declares_is_a_benchmark_failure_naming_the_hook(tmp_path):
    class Declares:
        from morph.hooks import hookimpl

        @hookimpl
        def morph_bench_models(self, folder, seed):
            return {"made-up": {"diffusion.model": str(folder / "x")}}

    manager = get_plugin_manager()
    plugin = Declares()
    manager.register(plugin)
    try:
        with pytest.raises(RuntimeError, match="no installed plugin declares a tiny 'nothing' model .*morph_bench_models"):
            bench_model(tmp_path, "nothing")
        assert bench_model(tmp_path / "again", "made-up") == {"diffusion.model": str(tmp_path / "again" / "x")}
    finally:
        manager.unregister(plugin)
