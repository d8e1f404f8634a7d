"""``morph animate``: put a motion clip on a finished run's asset, written as a new animation folder."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from ..console import console
from .outputs import _warnings_to_stderr


def animate_command(
    run: Path = typer.Argument(..., help="Finished run folder (its run.json complete)."),
    motion: Path = typer.Argument(..., help="Motion file: .bvh, .glb/.gltf animation, Live Link Face .csv, "
                                            "MPFB2 walk-cycle or FK-pose .json."),
    output: Path = typer.Option(..., "--output", "-o", help="New animation folder."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing animation folder."),
    fps: float = typer.Option(None, "--fps", help="Resample the clip to this frame rate (default: the file's; "
                                                  "at most 1000, the rate of the fastest motion capture)."),
    frames: str = typer.Option(None, "--frames", help="Frames A:B to keep, A included, B excluded, after --fps "
                                                      "(e.g. 0:40, 10:, :25; default: all)."),
    max_frames: int = typer.Option(20_000, "--max-frames", help="Refuse a clip of more frames (after --fps and "
                                                                "--frames) before any work: memory and disk grow "
                                                                "with the frames."),
    size: int = typer.Option(256, "--size", help="Pixels of one view in frames.png and preview.gif."),
    sheet_frames: int = typer.Option(8, "--sheet-frames", help="Frames on the contact sheet frames.png."),
    renderer: str = typer.Option(None, "--renderer", help="Renderer plugin of the previews (default: the run's, "
                                                          "else torch)."),
) -> None:
    """Animate a run: skinned + animated GLB and USD, contact sheet and GIF preview in a new folder."""
    from morph.animation.animate import animate_run
    from morph.prior import rich_progress

    from morph.interrupts import Interrupted

    try:
        with _warnings_to_stderr(), rich_progress(transient=True) as progress:
            result = animate_run(run, motion, output, overwrite=overwrite, fps=fps, frames=frames,
                                 sheet_columns=sheet_frames, size=size, renderer=renderer, progress=progress,
                                 max_frames=max_frames)
    except KeyboardInterrupt as exc:  # the folder is built under a temporary name, removed on the way out
        if isinstance(exc, Interrupted):
            raise
        raise Interrupted(f"interrupted; {output} was not written (an earlier folder there is kept as it was). "
                          f"Run the same command again to animate") from None
    document = result.document
    moved = f"{len(document['joints']['driven'])} joints" if document["joints"]["driven"] else "no joints"
    faces = f"{len(document['expressions']['driven'])} expressions" if document["expressions"]["driven"] else \
        "no expressions"
    console.print(f"{document['motion']['format']} clip: {document['frames']} frames at {document['fps']:g} fps "
                  f"({document['duration_s']:.2f} s), {moved}, {faces}", highlight=False)
    size_mb = sum(entry["bytes"] for entry in document.get("files", {}).values()) / 1e6
    console.print(f"[green]wrote[/] {escape(str(result.folder))} ({size_mb:,.1f} MB)", highlight=False)


def register(app: typer.Typer) -> None:
    app.command("animate")(animate_command)
