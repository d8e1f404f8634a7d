"""``morph doctor``: what this machine has and lacks for morph, each with the command that fixes it."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape

from ..console import console
from ..options import CONFIG_FILE


def doctor_command(
    overrides: list[str] = typer.Argument(None, help="Config overrides KEY=VALUE naming weights to check, "
                                                     "e.g. diffusion.name=sd15 diffusion.model=/models/sd15."),
    config_file: Path = CONFIG_FILE,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Check torch/CUDA, OpenGL, priors, diffusion and CLIP weights, the glTF validator and Ray (offline)."""
    from morph.doctor import run_checks

    config = None
    if overrides or config_file is not None:
        from morph.config import resolve_config

        config = resolve_config(config_file, overrides or [])
    checks = run_checks(config)
    if as_json:
        typer.echo(json.dumps([check.as_dict() for check in checks], indent=2))
        return
    from rich.table import Table

    table = Table("status", "check", "found", "fix")
    for check in checks:
        status = "[green]ok[/]" if check.ok else "[yellow]missing[/]"
        table.add_row(status, *(escape(str(text)) for text in (check.name, check.detail, check.fix)))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.command("doctor")(doctor_command)
