"""``morph run``: prompt -> run folder (mesh.obj, mesh.glb, textures, …)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from ..console import console
from ..options import CONFIG_FILE, DIFFUSION, DIFFUSION_PATH, GEOM, RENDERER, resolve_from_options


def run_command(
    overrides: list[str] = typer.Argument(None, help="Config overrides KEY=VALUE, e.g. optim.iterations=500."),
    prompt: str = typer.Option(None, "--prompt", "-p", help="What to make, e.g. 'an old sea captain'."),
    geom: str = GEOM,
    renderer: str = RENDERER,
    diffusion: str = DIFFUSION,
    diffusion_path: str = DIFFUSION_PATH,
    config_file: Path = CONFIG_FILE,
    output: Path = typer.Option(None, "--output", "-o", help="Run folder (default: runs/<prompt>)."),
    iterations: int = typer.Option(None, "--iterations", "-n", help="Shorthand for optim.iterations."),
    seed: int = typer.Option(None, "--seed", help="Shorthand for run.seed."),
    device: str = typer.Option(None, "--device", help="cpu, cuda, cuda:N or auto."),
    threads: int = typer.Option(None, "--threads", help="CPU threads (shorthand for run.threads; 0 = auto)."),
    wear: str = typer.Option(None, "--wear", help="Layers to wear, comma-separated asset names (`morph assets list`) "
                             "or 'auto' (an outfit from the prompt's words); shorthand for geometry.wear."),
    resume: bool = typer.Option(False, "--resume", help="Continue from the run folder's last checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder."),
    print_config: bool = typer.Option(False, "--print-config", help="Print the resolved config and exit."),
    describe: bool = typer.Option(False, "--describe", help="With --print-config: each key's description as a comment."),
    view: bool = typer.Option(False, "--view", help="Watch the run live in the browser (every run.view_every steps)."),
    host: str = typer.Option("127.0.0.1", "--host", help="With --view: address to listen on (0.0.0.0 to share)."),
    port: int = typer.Option(8080, "--port", help="With --view: port to listen on (an error if it is taken)."),
) -> None:
    """Optimise a prior's shape and an albedo field so renders match the prompt."""
    if resume and overwrite:
        from morph.run.engine import refuse_resume_and_overwrite

        refuse_resume_and_overwrite(output)
    if not print_config:
        from morph.owned_folder import check_output_path

        check_output_path(output or "runs")  # in a second, before plugins import (the engine checks again)
    options = {"prompt": prompt, "output": output, "threads": threads, "diffusion_path": diffusion_path,
               "iterations": iterations, "seed": seed, "device": device, "wear": wear}  # typed, above KEY=VALUE: an option wins
    config = resolve_from_options(config_file, overrides, geom, renderer, diffusion, options=options, resume=resume)
    if print_config:
        from morph.config import to_yaml
        from morph.config.describe import describe_yaml

        typer.echo(describe_yaml(config) if describe else to_yaml(config), nl=False)
        return
    if view:
        from morph.view.live import run_with_view

        result = run_with_view(config, resume=resume, overwrite=overwrite, host=host, port=port,
                               announce=console.print)
        console.print(f"[green]done:[/] {escape(str(result))}")
        return
    from morph.run import run

    result = run(config, resume=resume, overwrite=overwrite)
    console.print(f"[green]done:[/] {escape(str(result))}")


def register(app: typer.Typer) -> None:
    app.command("run")(run_command)
