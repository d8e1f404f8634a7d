"""morph-diffusion's broadcast hooks (entry point ``morph.hooks: diffusion``).

Adds ``morph dev tiny-models``: the CLI knows nothing of this plugin, so uninstalling
morph-diffusion removes the command. Imports only typer here; torch and diffusers load when
the command runs (``morph --help`` imports this module).
"""

from __future__ import annotations

from morph.hooks import hookimpl


@hookimpl
def morph_register_commands(app) -> None:
    from .commands import dev_app

    app.add_typer(dev_app, name="dev")


def _hub_file(repo: str, filename: str) -> str | None:
    """The cached path of one Hub file, or None; offline (never downloads)."""
    from huggingface_hub import try_to_load_from_cache

    found = try_to_load_from_cache(repo, filename)
    return found if isinstance(found, str) else None


def _weights_check(label: str, value: str, filename: str, setting: str):
    """ok when ``value`` is an existing path, or a Hub id whose ``filename`` is in the cache."""
    from pathlib import Path

    from huggingface_hub import constants

    from morph.doctor import Check

    if Path(value).expanduser().exists():
        return Check(label, True, f"configured path {value}")
    path = _hub_file(value, filename) if "/" in value and not value.startswith((".", "/", "~")) else None
    if path is not None:
        return Check(label, True, f"{value} in the Hub cache ({path})")
    if "/" not in value or value.startswith((".", "/", "~")):
        return Check(label, False, f"{setting}={value} does not exist", f"pass an existing path with {setting}=PATH")
    return Check(label, False, f"{value} is not in the Hub cache {constants.HF_HUB_CACHE}",
                 f"hf download {value} (with network access), or pass a local copy with {setting}=PATH")


@hookimpl
def morph_doctor_checks(config) -> list:
    """Whether the weights of sd15 and mvdream are in the Hugging Face cache or at the configured
    paths (``config``: the run config doctor was given, else each prior's defaults); offline."""
    from .mvdream import MVDreamPrior
    from .sd15 import SD15Prior

    selected = str(config.diffusion.name) if config is not None and "diffusion" in config else None
    checks = []
    for name, cls in (("sd15", SD15Prior), ("mvdream", MVDreamPrior)):
        if selected is not None and selected not in (name, "lora" if name == "sd15" else name):
            continue
        values = config.diffusion if selected is not None else cls.Config()
        if name == "sd15":
            checks.append(_weights_check(f"weights: {selected or name} (Stable Diffusion 1.5)", str(values.model),
                                         "unet/config.json", "diffusion.model"))
        else:
            checks.append(_weights_check("weights: mvdream (MVDream checkpoint)", str(values.model),
                                         str(values.file), "diffusion.model"))
            checks.append(_weights_check("weights: mvdream (SD2.1-base text encoder)", str(values.text_encoder),
                                         "text_encoder/config.json", "diffusion.text_encoder"))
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
