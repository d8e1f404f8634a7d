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
    as_json: bool = typer.Option(False, "--json", help="Print the config overrides as JSON."),
) -> None:
    """Write tiny SD1.5 / LoRA / MVDream models in their real on-disk formats (no download)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from .tiny import write_tiny_models

    models = write_tiny_models(directory, seed=seed, overwrite=overwrite)
    overrides = models.overrides()
    if as_json:
        typer.echo(json.dumps(overrides, indent=2))
        return
    table = Table("--diffusion", "overrides (also in manifest.json)")
    for name, values in overrides.items():
        table.add_row(name, escape(" ".join(f"diffusion.{key}={json.dumps(value)}" for key, value in values.items())))
    console = Console()
    console.print(f"tiny models written to [bold]{escape(str(models.root))}[/]")  # a path prints literally
    console.print(table)
