"""morph-diffusion's broadcast hooks (entry point ``morph.hooks: diffusion``).

Adds ``morph dev tiny-models``: the CLI knows nothing of this plugin, so uninstalling
morph-diffusion removes the command. Declares its default weights (``morph weights``, doctor). Imports only typer here; torch and diffusers load when
the command runs (``morph --help`` imports this module).
"""

from __future__ import annotations

from morph.hooks import hookimpl


@hookimpl
def morph_register_commands(app) -> None:
    from .commands import dev_app

    app.add_typer(dev_app, name="dev")


@hookimpl
def morph_weight_sources(config) -> list:
    """The default weights of sd15, lora and mvdream (``morph weights list|fetch``): :mod:`.catalog`."""
    from .catalog import diffusion_sources

    return diffusion_sources(config)


@hookimpl
def morph_doctor_checks(config) -> list:
    """One line per default source of sd15 and mvdream (lora's base is sd15's): present or missing, from
    the configured paths or the Hugging Face cache (``config``: the run config doctor was given, else
    each prior's defaults); offline, the same lookups as ``morph weights list``."""
    from morph.doctor import Check

    from .catalog import diffusion_sources

    checks = []
    for source in diffusion_sources(config):
        if source.plugin == "lora" and (config is None or "diffusion" not in config):
            continue  # the same files as sd15's line
        state = source.status()
        fix = "" if state.present else (f"morph weights fetch {source.plugin} (with network access), or pass "
                                         f"{source.instead}")
        checks.append(Check(f"weights: {source.plugin} {source.part}", state.present, state.detail, fix))
    return checks


@hookimpl
def morph_bench_models(folder, seed: int) -> dict:
    """The tiny models of ``morph dev tiny-models`` (``folder/diffusion``), as the bench's config
    overrides per plugin: ``{"sd15": {"diffusion.model": …}, "lora": {…}, "mvdream": {…}}``."""
    from pathlib import Path

    from .tiny import write_tiny_models

    models = write_tiny_models(Path(folder) / "diffusion", seed=seed, overwrite=True)
    return {name: {f"diffusion.{key}": value for key, value in overrides.items()}
            for name, overrides in models.overrides().items()}


@hookimpl
def morph_bench_suites() -> list:
    """``morph bench diffusion`` and ``morph bench recipe`` (full-size random-initialised MVDream)."""
    from .bench import suites

    return suites()
