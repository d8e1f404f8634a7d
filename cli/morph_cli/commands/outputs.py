"""``morph render``, ``morph edit``, ``morph swap-texture`` and ``morph vrm``: work on finished run folders."""

from __future__ import annotations

import contextlib
import json
import warnings
from pathlib import Path
from typing import Iterator

import typer
from rich.markup import escape

from ..console import console, err_console


@contextlib.contextmanager
def _warnings_to_stderr() -> Iterator[None]:
    """Show core warnings (clamped coefficients, prior version changes) as one line each."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            for warning in caught:
                err_console.print(f"[yellow]warning:[/] {escape(str(warning.message))}", highlight=False)


def render_command(
    run: Path = typer.Argument(..., help="Run folder."),
    output: Path = typer.Option(None, "--output", "-o", help="PNG to write (default: RUN/turntable.png)."),
    renderer: str = typer.Option(None, "--renderer", help="Renderer plugin (default: the run's, else torch)."),
    size: int = typer.Option(None, "--size", help="Pixels per view (default: the run's run.turntable_resolution)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing -o file."),
) -> None:
    """Turntable contact sheet of a run: front, left, back, right; albedo above, textureless below."""
    from morph.run.editing import render_run

    with _warnings_to_stderr():
        path = render_run(run, output, renderer=renderer, size=size, overwrite=overwrite)
    console.print(f"[green]wrote[/] {escape(str(path))}", highlight=False)


def edit_command(
    run: Path = typer.Argument(..., help="Run folder to start from."),
    set_values: list[str] = typer.Option(..., "--set", help="Coefficient to change, NAME=VALUE, e.g. pc1=-1.64 "
                                                            "(repeat for several)."),
    output: Path = typer.Option(..., "--output", "-o", help="New run folder."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
    as_json: bool = typer.Option(False, "--json", help="Print the changes as JSON."),
) -> None:
    """New shape from a run's coefficients (clamped to the prior's box): skeleton refitted, textures kept."""
    from morph.owned_folder import check_output_path
    from morph.run.editing import edit_run, parse_set_values

    check_output_path(output)  # before the run and its prior load
    with _warnings_to_stderr():
        result = edit_run(run, parse_set_values(set_values), output, overwrite=overwrite)
    if as_json:
        typer.echo(json.dumps({"output": str(result.folder), "changes": [
            {"name": c.name, "before": c.before, "requested": c.requested, "after": c.after, "clamped": c.clamped}
            for c in result.changes]}, indent=2))
        return
    from rich.table import Table

    table = Table("coefficient", "before", "requested", "after")
    for change in result.changes:
        after = f"[yellow]{change.after:g} (clamped)[/]" if change.clamped else f"{change.after:g}"
        table.add_row(change.name, f"{change.before:g}", f"{change.requested:g}", after)
    console.print(table)
    console.print(f"[green]wrote[/] {escape(str(result.folder))}", highlight=False)


def swap_texture_command(
    shape_run: Path = typer.Argument(..., help="Run A: the shape."),
    texture_run: Path = typer.Argument(..., help="Run B: the textures (same prior as A)."),
    output: Path = typer.Option(..., "--output", "-o", help="New run folder."),
    part: list[str] = typer.Option(None, "--part", help="Swap only this part's texture, matched by name in both "
                                                        "runs (repeat, or comma-separate, for several); every other "
                                                        "part keeps A's. Part names are the prior's tile_names: the "
                                                        "prior's own name for the body (e.g. body), the layers of "
                                                        "the run's wear in run.json, as morph view's Show toggles "
                                                        "name them. Default: every texture is B's."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
) -> None:
    """A's shape with B's textures (all, or those of the parts --part names), written as a new run folder."""
    from morph.owned_folder import check_output_path
    from morph.run.editing import swap_texture

    check_output_path(output)  # before the runs and their prior load
    parts = [name.strip() for item in part for name in item.split(",") if name.strip()] if part else None
    with _warnings_to_stderr():
        folder = swap_texture(shape_run, texture_run, output, overwrite=overwrite, parts=parts)
    console.print(f"[green]wrote[/] {escape(str(folder))}", highlight=False)


def vrm_command(
    run: Path = typer.Argument(..., help="Finished run folder of a humanoid prior (e.g. body)."),
    output: Path = typer.Option(..., "--output", "-o", help="VRM file to write (.vrm)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing file."),
    author: list[str] = typer.Option(None, "--author", help="Author named in the VRM meta (repeat for several; "
                                                            "default: morph)."),
) -> None:
    """The run's asset as a VRM 1.0 avatar: humanoid bones, expression presets from ARKit's shapes, licences."""
    from morph.run.vrm import export_run_vrm

    with _warnings_to_stderr():
        path = export_run_vrm(run, output, overwrite=overwrite, authors=list(author) if author else None)
    console.print(f"[green]wrote[/] {escape(str(path))}", highlight=False)


def register(app: typer.Typer) -> None:
    app.command("render")(render_command)
    app.command("edit")(edit_command)
    app.command("swap-texture")(swap_texture_command)
    app.command("vrm")(vrm_command)
