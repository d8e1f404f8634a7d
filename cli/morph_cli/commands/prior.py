"""``morph prior build|info|fetch``: make a prior file, inspect one, fetch a plugin's data."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape

from ..console import console

prior_app = typer.Typer(help="Build, inspect and fetch geometric priors (3D morphable models).",
                        no_args_is_help=True)


@prior_app.command("build")
def build_command(
    source: str = typer.Argument(..., help="A folder of same-topology OBJ files, or sampler:NAME "
                                           "(a geometry plugin with a sampler, e.g. sampler:body)."),
    output: Path = typer.Option(..., "-o", "--output", help="Prior file to write (.safetensors)."),
    num_components: int = typer.Option(100, "-k", "--num-components", help="Number of components K."),
    basis: str = typer.Option("pca", "--basis", help="pca (principal components) or raw "
                                                     "(the shapes' difference vectors: thesis ablation)."),
    sigma_units: bool = typer.Option(False, "--sigma-units", help="Scale PCs to one standard deviation."),
    name: str = typer.Option(None, "--name", help="Name recorded in the file (default: the file stem)."),
    num_shapes: int = typer.Option(None, "--num-shapes", help="Shapes to draw from a sampler."),
    seed: int = typer.Option(None, "--seed", help="Seed of a sampler."),
    as_json: bool = typer.Option(False, "--json", help="Print the new prior's info as JSON."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing -o file."),
) -> None:
    """Build a prior (PCA + AABB) from same-topology meshes; writes one file atomically."""
    from morph.prior import build_prior, describe_model, rich_progress

    with rich_progress(transient=True) as progress:
        model = build_prior(source, output, num_components=num_components, basis=basis,
                            sigma_units=sigma_units, name=name or "", num_shapes=num_shapes, seed=seed,
                            progress=progress, overwrite=overwrite)
    info = describe_model(model)
    info["path"] = str(output)
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    console.print(f"wrote {output}", highlight=False, markup=False)
    _print_table(info)


@prior_app.command("info")
def info_command(
    prior: str = typer.Argument(..., help="A prior file (.safetensors) or a geometry plugin name."),
    settings: list[str] = typer.Argument(None, help="Plugin settings geometry.KEY=VALUE, e.g. geometry.rig=game_engine."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Counts of a prior: vertices, triangles, quads, UVs, UDIM tiles, K, bounds, joints, rig and rest pose…"""
    from morph.errors import ConfigError
    from morph.prior import prior_info

    if settings and (Path(prior).suffix == ".safetensors" or Path(prior).is_file()):
        raise ConfigError(f"settings {' '.join(settings)} apply to a geometry plugin, not to the prior file {prior}")
    overrides = {}
    if settings:
        from morph.testing.runner import parse_settings

        try:
            overrides = parse_settings("geometry", prior, settings)
        except ConfigError as error:  # its messages speak of check-plugin's --set
            raise ConfigError(str(error).replace("--set ", "setting ", 1)) from None
    info = prior_info(prior, overrides)
    if as_json:
        typer.echo(json.dumps(info, indent=2))
        return
    _print_table(info)


@prior_app.command("fetch")
def fetch_command(
    name: str = typer.Argument(..., help="Geometry plugin whose public data to download."),
    url: str = typer.Option(None, "--url", help="Download from this URL instead of the plugin's default."),
    dest: Path = typer.Option(None, "--dest", help="Unpack here instead of the morph user cache."),
) -> None:
    """Download and unpack the public data a geometry plugin reads (e.g. ICT FaceKit)."""
    from morph.prior import fetch_prior

    console.print(f"{name}: data at {fetch_prior(name, url, dest)}", highlight=False, markup=False)


def _summary(key: str, value) -> str:
    if key == "bounds":
        lower, upper = value["lower"], value["upper"]
        return f"a in [{min(lower):.3g}, {max(lower):.3g}], b in [{min(upper):.3g}, {max(upper):.3g}] (--json: all)"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value)
    return str(value)


def _print_table(info: dict) -> None:
    from rich.table import Table

    table = Table("property", "value")
    for key, value in info.items():
        table.add_row(escape(str(key)), escape(_summary(key, value)))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.add_typer(prior_app, name="prior")
