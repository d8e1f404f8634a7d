"""The tiny models a benchmark runs with, as the installed plugins declare them.

A suite that needs a model (``contention``: the tiny SD1.5; the GPU check's run: the tiny MVDream)
asks the plugins through the ``morph_bench_models`` hook instead of naming a plugin's command or
files; morph-diffusion answers with the models of ``morph dev tiny-models``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["bench_models", "bench_model"]


def bench_models(folder: str | Path, seed: int = 0) -> dict[str, dict]:
    """``{plugin name: {dotted config key: value}}`` of every installed plugin's tiny models,
    written under ``folder`` (created)."""
    from ..hooks import get_plugin_manager

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    found: dict[str, dict] = {}
    for declared in get_plugin_manager().hook.morph_bench_models(folder=folder, seed=seed):
        found.update(declared or {})
    return found


def bench_model(folder: str | Path, name: str, seed: int = 0) -> dict:
    """The config overrides of the tiny model of plugin ``name`` (e.g. "sd15"), written under
    ``folder``; RuntimeError (a benchmark's failure, reported as its result) when no plugin has one."""
    models = bench_models(folder, seed)
    if name not in models:
        raise RuntimeError(f"no installed plugin declares a tiny {name!r} model for benchmarks (hook "
                           f"morph_bench_models; morph-diffusion does): is morph-diffusion installed?")
    return models[name]
