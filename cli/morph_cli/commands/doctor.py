"""``morph doctor``: what this machine has and lacks for morph, each with the command that fixes it."""

from __future__ import annotations

import json
from pathlib import Path

import typer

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
        from morph.run import resolve_config

        config = resolve_config(config_file, overrides or [])
    checks = run_checks(config)
    if as_json:
        typer.echo(json.dumps([check.as_dict() for check in checks], indent=2))
        return
    print_checks(checks)


def print_checks(checks) -> None:
    """One entry per check: status, name and what was found, wrapped to the terminal; then the fix.

    A fix is a command to copy: it is printed whole on its own line (soft-wrapped by the terminal,
    never cut or broken by rich), which a table column narrower than the command could not do.
    """
    from rich.table import Table
    from rich.text import Text

    for check in checks:
        grid = Table.grid(padding=(0, 1))
        grid.add_column(width=7, no_wrap=True)
        grid.add_column(ratio=1, overflow="fold")
        status = Text("ok", style="green") if check.ok else Text("missing", style="yellow")
        grid.add_row(status, Text.assemble((str(check.name), "bold"), ": ", str(check.detail)))
        console.print(grid)
        if check.fix:
            console.print(f"        fix: {check.fix}", markup=False, highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.command("doctor")(doctor_command)
