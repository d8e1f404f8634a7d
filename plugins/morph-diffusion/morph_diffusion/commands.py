"""``morph dev tiny-models``: tiny random-weight models for tests and plugin authors.

Registered by :mod:`morph_diffusion.hooks`; the command only parses and prints, the work is
:func:`morph_diffusion.tiny.write_tiny_models` (imported when the command runs).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

dev_app = typer.Typer(help="Developer tools: tiny random-weight models for tests and plugin authors.",
                      no_args_is_help=True)


@dev_app.command("tiny-models")
def tiny_models_command(
    directory: Path = typer.Argument(..., help="Folder to create (e.g. /tmp/morph-tiny)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random weights."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing folder."),
    extras: bool = typer.Option(True, "--extras/--no-extras",
                                help="Also the tiny models other plugins add (morph-metrics: a random-weight CLIP "
                                     "for trying `morph score`)."),
    as_json: bool = typer.Option(False, "--json", help="Print the config overrides as JSON."),
) -> None:
    """Write tiny SD1.5 / LoRA / MVDream models (and a tiny CLIP) in their real on-disk formats (no download).

    Every weight is random: the models load and run like the real ones, but make nothing worth keeping.
    """
    from .tiny import write_tiny_models

    models = write_tiny_models(directory, seed=seed, overwrite=overwrite, extras=extras)
    if as_json:
        typer.echo(json.dumps(models.overrides(), indent=2))
        return
    import shutil

    for line in tiny_models_report(models, width=shutil.get_terminal_size().columns):
        typer.echo(line)


def _override(key: str, value) -> str:
    """``diffusion.KEY=VALUE`` as one shell word (quoted where the shell needs it)."""
    import shlex

    return shlex.quote(f"diffusion.{key}={value if isinstance(value, str) else json.dumps(value)}")


def tiny_models_report(models, width: int = 80) -> list[str]:
    """What the command prints: prose wrapped to ``width``, each setting and command whole on its own line."""
    import textwrap

    def prose(text: str) -> list[str]:
        return textwrap.wrap(text, width=max(width, 40), break_long_words=False, break_on_hyphens=False)

    lines = prose(f"tiny models with RANDOM weights written to {models.root} (for tests and trying commands; "
                  f"they make nothing worth keeping)")
    for name, values in models.overrides().items():
        lines.append(f"--diffusion {name}, with (also in manifest.json):")
        lines += [f"    {_override(key, value)}" for key, value in values.items()]
    for extra in models.extras:
        if "skipped" in extra:
            lines += prose(f"note: {extra['skipped']}")
            continue
        path = models.root / extra["path"]
        lines += prose(f"{extra['path']}/: {extra['what']}")
        lines.append(f"    {extra['use'].format(path=path)}")
    return lines
