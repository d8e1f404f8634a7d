"""``morph list-plugins`` and ``morph check-plugin``."""

from __future__ import annotations

import json

import typer

from ..console import console


def list_plugins_command(
    check: bool = typer.Option(False, "--check", help="Import every plugin and report its status."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    kind: str = typer.Option(None, "--kind", help="Only this kind: geometry, renderer, diffusion, metric."),
) -> None:
    """List installed plugins (from package metadata; --check imports them)."""
    from morph.registry import list_plugins

    infos = list_plugins(kind, check=check)
    if as_json:
        typer.echo(json.dumps([info.as_dict() for info in infos], indent=2))
        return
    from rich.table import Table

    table = Table("kind", "name", "distribution", "version", "status", "description / error")
    for info in infos:
        style = {"ok": "green", "error": "red"}.get(info.status, "")
        table.add_row(info.kind, info.name, info.distribution, info.version,
                      f"[{style}]{info.status}[/]" if style else info.status, info.error or info.description)
    console.print(table)


def check_plugin_command(
    plugin: str = typer.Argument(..., help="KIND:NAME, e.g. geometry:body"),
    pytest_args: list[str] = typer.Argument(None, help="Extra arguments for pytest."),
) -> None:
    """Run morph's conformance suite (morph.testing) against one installed plugin."""
    from morph.testing.runner import run_conformance

    kind, _, name = plugin.partition(":")
    raise typer.Exit(run_conformance(kind, name, pytest_args or []))


def register(app: typer.Typer) -> None:
    app.command("list-plugins")(list_plugins_command)
    app.command("check-plugin")(check_plugin_command)
