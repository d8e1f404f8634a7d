"""``morph score``: MV-CLIP (or another metric) of run folders and mesh files; ``--compare`` for win ratios."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import Iterator

import typer
from rich.markup import escape

from ..console import console, err_console, print_notice


#: the sections ``morph score`` builds (and ``--set`` may configure)
SECTIONS = ("metric", "renderer")


def score_config(metric: str, renderer: str, model: str | None = None, settings: list[str] | None = None):
    """The resolved config of ``morph score``: the metric and renderer sections, ``--set`` as dotlist overrides."""
    from morph.run import resolve_config
    from morph.errors import ConfigError

    for item in settings or []:
        key, sep, _ = item.partition("=")
        if not sep or "." not in key:
            raise ConfigError(f"--set {item!r} is not SECTION.KEY=VALUE (e.g. metric.num_threads=2)")
        if key.partition(".")[0] not in SECTIONS:
            raise ConfigError(f"--set {item!r}: morph score configures only the metric and renderer sections")
    from morph.config import shorthand_values

    return resolve_config(overrides=list(settings or []), plugins={"metric": metric, "renderer": renderer},
                          sections=SECTIONS, values=shorthand_values({"model": model}))


#: --views values -> turntable projections
VIEWS = {"ortho": "orthographic", "orthographic": "orthographic", "perspective": "perspective"}


def projection_option(views: str) -> str:
    """``--views`` text -> the turntable projection, or a one-line error naming the choices."""
    from morph.errors import ConfigError

    if views not in VIEWS:
        raise ConfigError(f"--views {views!r} is not ortho or perspective; use --views ortho (the thesis' "
                          f"orthographic views) or --views perspective")
    return VIEWS[views]


def _print_rows(rows: list[dict]) -> None:
    from rich.table import Table

    show_method = any(r["method"] for r in rows)
    table = Table(*(["method"] if show_method else []), "path", "prompt", "albedo", "color", "shape")
    for r in rows:
        table.add_row(*map(escape, ([str(r["method"])] if show_method else []) + [str(r["path"]), str(r["prompt"]),
                                                                                 str(r["albedo"])]),
                      f"{r['color']:.2f}", f"{r['shape']:.2f}")
    console.print(table)


def _print_summary(summary: list[dict]) -> None:
    from rich.table import Table

    table = Table("method", "prompts", "color", "shape", "win ratio color", "win ratio shape",
                  title="mean score and win ratio per method")
    for s in summary:
        table.add_row(escape(str(s["method"])), str(s["prompts"]), f"{s['mean_color']:.2f}", f"{s['mean_shape']:.2f}",
                      f"{s['win_ratio_color']:.2f}", f"{s['win_ratio_shape']:.2f}")
    console.print(table)


def _write_csv(path: Path, rows: list[dict]) -> None:
    import csv
    import io

    from morph.atomic import write_text

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["method", "prompt", "path", "kind", "albedo", "color", "shape"])
    writer.writeheader()
    writer.writerows(rows)
    write_text(path, buffer.getvalue())


def score_command(
    paths: list[Path] = typer.Argument(None, help="Run folders and/or mesh files (OBJ, GLB, USD, PLY…) to score."),
    prompt: str = typer.Option(None, "--prompt", "-p", help="Prompt for every path (run folders default to their own)."),
    prompts_file: Path = typer.Option(None, "--prompts", help="JSON {path: prompt} or CSV `path,prompt` file."),
    compare: Path = typer.Option(None, "--compare", help="Comparison table (CSV `method,prompt,path` or JSON list): "
                                                         "scores all and prints the win ratio per method."),
    metric_name: str = typer.Option("mvclip", "--metric", help="Metric plugin."),
    model: str = typer.Option(None, "--model", help="Metric model folder (mvclip: an export-clip folder)."),
    renderer_name: str = typer.Option("torch", "--renderer", help="Renderer plugin for the turntables."),
    size: int = typer.Option(224, "--size", help="Render side in pixels (>= 224)."),
    views: str = typer.Option("ortho", "--views", help="ortho: the thesis' orthographic front/left/back/right "
                                                        "(default); perspective: fov 30°, elevation 10° turntables."),
    up: str = typer.Option("y", "--up", help="Up axis of mesh files: y (glTF, most OBJ) or z (morph world); USD files declare their own."),
    settings: list[str] = typer.Option(None, "--set", help="Plugin setting SECTION.KEY=VALUE, e.g. metric.device=cuda."),
    json_path: Path = typer.Option(None, "--json", help="Write the scores (and comparison summary) as JSON."),
    csv_path: Path = typer.Option(None, "--csv", help="Write one row per mesh as CSV."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing --json or --csv file."),
) -> None:
    """Score meshes against prompts with MV-CLIP on color (albedo) and shape (textureless) turntables.

    Each run folder or mesh file is rendered from the front, left, back and right (orthographic, as the thesis;
    --views perspective for pinhole turntables), with albedo × shading (color) and textureless (shape).

    Mesh files from other tools use their texture, vertex colours or material colour, else grey.

    --compare TABLE: one mesh per method and prompt, CSV with header `method,prompt,path` or JSON list.

    Table paths are relative to the table; JSON rows are {"method": …, "prompt": …, "path": …} objects.

    --compare prints each method's mean score and win ratio: the fraction of prompts it wins (ties share).
    """
    from morph.io.mesh_file import check_up
    from morph.scoring.targets import build_targets

    projection = projection_option(views)
    check_up(up)  # before any mesh is read or model loaded
    with _claimed_outputs({"--json": json_path, "--csv": csv_path}, overwrite, list(paths or [])):  # before any loads
        targets = build_targets(list(paths or []), prompt, prompts_file, compare)
        _score(targets, metric_name, renderer_name, model, settings, size, up, projection, compare, json_path,
               csv_path)


@contextlib.contextmanager
def _claimed_outputs(files: dict, overwrite: bool, inputs: list[Path]) -> Iterator[None]:
    """Claim every output file given (option -> path or None) for the whole command (``claim_file``);
    one that is also a mesh being scored is refused, --overwrite or not."""
    from morph.errors import ConfigError
    from morph.owned_folder import claim_file

    given = {option: Path(path) for option, path in files.items() if path is not None}
    if len(given) == 2 and len({os.path.abspath(p) for p in given.values()}) == 1:
        raise ConfigError(f"--json and --csv name the same file {next(iter(given.values()))}; give each its own")
    scored = {os.path.abspath(p) for p in inputs}
    for option, path in given.items():
        if os.path.abspath(path) in scored:
            raise ConfigError(f"{option} {path} is one of the meshes being scored; write the scores to another file")
    with contextlib.ExitStack() as stack:
        for option, path in given.items():
            stack.enter_context(claim_file(path, "morph score", overwrite, option=option, noun=option[2:].upper(),
                                           example=f"scores.{option[2:]}"))
        yield


def _score(targets, metric_name: str, renderer_name: str, model, settings, size: int, up: str, projection: str,
           compare, json_path: Path | None, csv_path: Path | None) -> None:
    from morph.config import create_plugin
    from morph.scoring.compare import summarise_methods
    from morph.scoring.score import score_targets

    config = score_config(metric_name, renderer_name, model, settings)
    metric = create_plugin(config, "metric")
    print_notice(metric)
    renderer = create_plugin(config, "renderer")
    with err_console.status("scoring") as status:
        rows = score_targets(targets, metric, renderer, size=size, up=up, projection=projection,
                             progress=lambda i, t: status.update(
                                 f"scoring {i + 1}/{len(targets)}: {escape(str(t.path))}"))
    _print_rows(rows)
    result = {"metric": metric_name, "renderer": renderer_name, "size": size, "views": projection, "results": rows}
    if compare is not None:
        result["summary"] = summarise_methods(rows)
        _print_summary(result["summary"])
    if json_path is not None:
        from morph.atomic import write_json

        write_json(json_path, result)
    if csv_path is not None:
        _write_csv(csv_path, rows)


def register(app: typer.Typer) -> None:
    app.command("score")(score_command)
