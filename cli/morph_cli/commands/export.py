"""``morph export RUN --format fbx``: a finished run or animation folder as an engine-ready file."""

from __future__ import annotations

from enum import Enum
from pathlib import Path

import typer
from rich.markup import escape

from ..console import console


class ExportFormat(str, Enum):
    fbx = "fbx"


def export_command(
    folder: Path = typer.Argument(..., help="Run folder (morph run) or animation folder (morph animate)."),
    format: ExportFormat = typer.Option(..., "--format", "-f", help="File format: fbx (Unity, Unreal; written by "
                                                                     "Blender's FBX exporter)."),
    output: Path = typer.Option(None, "--output", "-o", help="File to write (default: FOLDER.fbx beside the "
                                                             "folder)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing file."),
    lod: str = typer.Option(None, "--lod", help="A level of detail of the run (a name of its export.lods, e.g. "
                                                "proxy741) instead of the main mesh; default output "
                                                "FOLDER.NAME.fbx."),
) -> None:
    """The folder's asset as one FBX: skeleton, weights, shape keys, embedded textures and, for an animation, its
    take; centimetres, y-up, as Unity and Unreal import it. Needs Blender (see morph doctor)."""
    from morph.run.fbx import export_fbx

    result = export_fbx(folder, output, overwrite=overwrite, lod=lod)
    take = f" (take {result.take!r} at {result.fps:g} fps)" if result.take else ""
    console.print(f"[green]wrote[/] {escape(str(result.path))}{escape(take)}", highlight=False)


def register(app: typer.Typer) -> None:
    app.command("export")(export_command)
