"""``morph run``: prompt -> run folder (mesh.obj, mesh.glb, textures, …)."""

from __future__ import annotations

from pathlib import Path

import typer

from ..console import console


def resolve_from_options(config_file: Path | None, overrides: list[str] | None, geom: str | None,
                         renderer: str | None, diffusion: str | None, metric: str | None = None,
                         extra: dict | None = None):
    """Config layering shared by commands that take --config/--geom/... and KEY=VALUE overrides."""
    from morph.config import resolve_config

    dotlist = list(overrides or [])
    for key, value in (extra or {}).items():
        if value is not None:
            dotlist.append(f"{key}={value}")
    return resolve_config(config_file, dotlist, plugins={"geometry": geom, "renderer": renderer,
                                                         "diffusion": diffusion, "metric": metric})


def run_command(
    overrides: list[str] = typer.Argument(None, help="Config overrides KEY=VALUE, e.g. optim.iterations=500."),
    prompt: str = typer.Option(None, "--prompt", "-p", help="What to make, e.g. 'an old sea captain'."),
    geom: str = typer.Option(None, "--geom", help="Geometric prior (default: body)."),
    renderer: str = typer.Option(None, "--renderer", help="Renderer (default: torch)."),
    diffusion: str = typer.Option(None, "--diffusion", help="Diffusion prior (default: mvdream)."),
    diffusion_path: str = typer.Option(None, "--diffusion-path",
                                       help="Local weights (folder or file) or Hub id of the diffusion prior."),
    config_file: Path = typer.Option(None, "--config", "-c", help="YAML config file (may use `extends:`)."),
    output: Path = typer.Option(None, "--output", "-o", help="Run folder (default: runs/<prompt>)."),
    iterations: int = typer.Option(None, "--iterations", "-n", help="Shorthand for optim.iterations."),
    seed: int = typer.Option(None, "--seed", help="Shorthand for run.seed."),
    device: str = typer.Option(None, "--device", help="cpu, cuda, cuda:N or auto."),
    resume: bool = typer.Option(False, "--resume", help="Continue from the run folder's last checkpoint."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run folder."),
    print_config: bool = typer.Option(False, "--print-config", help="Print the resolved config and exit."),
) -> None:
    """Optimise a prior's shape and an albedo field so renders match the prompt."""
    extra = {"run.prompt": _quote(prompt), "diffusion.model": _quote(diffusion_path),
             "run.output": _quote(str(output) if output else None), "optim.iterations": iterations,
             "run.seed": seed, "run.device": device}
    config = resolve_from_options(config_file, overrides, geom, renderer, diffusion, extra=extra)
    if print_config:
        from morph.config import to_yaml

        typer.echo(to_yaml(config), nl=False)
        return
    from morph.run.engine import run

    result = run(config, resume=resume, overwrite=overwrite)
    console.print(f"[green]done:[/] {result}")


def _quote(value: str | None) -> str | None:
    """Dotlist values are YAML: quote free text so 'a: b' or '1e3' stay strings."""
    if value is None:
        return None
    return "'" + value.replace("'", "''") + "'"


def register(app: typer.Typer) -> None:
    app.command("run")(run_command)
