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


@hookimpl
def morph_doctor_checks() -> list:
    """Which default weights of sd15 and mvdream are in the Hugging Face cache (offline)."""
    from huggingface_hub import constants

    from morph.doctor import Check

    from .mvdream import MVDREAM_FILE, MVDREAM_REPO, SD21_BASE_REPO
    from .sd_loading import SD15_REPO

    wanted = [("sd15", "Stable Diffusion 1.5", SD15_REPO, "unet/config.json", "--diffusion-path PATH"),
              ("mvdream", "MVDream checkpoint", MVDREAM_REPO, MVDREAM_FILE, "--diffusion-path PATH"),
              ("mvdream", "SD2.1-base text encoder", SD21_BASE_REPO, "text_encoder/config.json",
               "diffusion.text_encoder=PATH")]
    checks = []
    for prior, what, repo, filename, setting in wanted:
        path = _hub_file(repo, filename)
        if path is not None:
            checks.append(Check(f"weights: {prior} ({what})", True, f"{repo} in the Hub cache ({path})"))
        else:
            checks.append(Check(f"weights: {prior} ({what})", False,
                                f"{repo} is not in the Hub cache {constants.HF_HUB_CACHE}",
                                f"hf download {repo} (with network access), or pass a local copy with {setting}"))
    return checks


@hookimpl
def morph_bench_suites() -> list:
    from .bench import suites

    return suites()
