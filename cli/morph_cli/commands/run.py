"""``morph run``: prompt -> run folder (mesh.obj, mesh.glb, textures, …)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..console import console
from ..options import CONFIG_FILE, DIFFUSION, DIFFUSION_PATH, GEOM, RENDERER, quote, resolve_from_options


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
    resume: bool = typer.Option(False, "--resume", help="Continue from the run folder's last checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder."),
    print_config: bool = typer.Option(False, "--print-config", help="Print the resolved config and exit."),
) -> None:
    """Optimise a prior's shape and an albedo field so renders match the prompt."""
    extra = {"run.prompt": quote(prompt), "diffusion.model": quote(diffusion_path),
             "run.output": quote(str(output) if output else None), "optim.iterations": iterations,
             "run.seed": seed, "run.device": device}
    config = resolve_from_options(config_file, overrides, geom, renderer, diffusion, extra=extra)
    if print_config:
        from morph.config import to_yaml

        typer.echo(to_yaml(config), nl=False)
        return
    from morph.run.engine import run

    result = run(config, resume=resume, overwrite=overwrite)
    console.print(f"[green]done:[/] {result}")


def register(app: typer.Typer) -> None:
    app.command("run")(run_command)
