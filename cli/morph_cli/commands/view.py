"""``morph view``: a run folder or a batch folder in the browser (viser)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..console import console

HOST = typer.Option("127.0.0.1", "--host", help="Address to listen on; 0.0.0.0 shares the viewer on the network.")
PORT = typer.Option(8080, "--port", help="Port to listen on (an error if it is taken).")


def view_command(
    path: Path = typer.Argument(..., help="Run folder; animation folder (morph animate) to play it; batch folder (with index.jsonl) for a gallery."),
    host: str = HOST,
    port: int = PORT,
    components: int = typer.Option(10, "--components", help="Shape sliders for the first N coefficients."),
) -> None:
    """Look at a run in the browser: turn it, re-shape it, swap textures, save as a new run; play an animation."""
    from morph.view.launch import view

    view(path, host=host, port=port, components=components, announce=console.print)


def register(app: typer.Typer) -> None:
    app.command("view")(view_command)
