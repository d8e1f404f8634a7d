"""``morph batch``: a prompts file -> one run folder per row, locally or on a Ray cluster."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape

from ..console import console, err_console, print_warning
from ..options import (CONFIG_FILE, DIFFUSION, DIFFUSION_PATH, GEOM, NUM_GPUS, RAY_ADDRESS, RENDERER, RESOURCES,
                       RUNTIME_ENV, WORKERS, batch_resolver)


def batch_command(
    prompts_file: Path = typer.Argument(..., help="Prompts: .txt (one a line), .csv or .jsonl (per-row overrides)."),
    overrides: list[str] = typer.Argument(None, help="Config overrides KEY=VALUE for every row."),
    out_dir: Path = typer.Option(..., "--output", "-o", help="Batch folder: one run folder per row, index.jsonl."),
    ray_address: str = RAY_ADDRESS,
    num_gpus: float = NUM_GPUS,
    resources: str = RESOURCES,
    workers: int = WORKERS,
    runtime_env: str = RUNTIME_ENV,
    retries: int = typer.Option(1, "--retries", help="Extra attempts for a failed row."),
    score: bool = typer.Option(False, "--score", help="MV-CLIP of every finished row into the index."),
    seed: int = typer.Option(None, "--seed", help="Shorthand for run.seed of every row (a row's seed wins)."),
    geom: str = GEOM,
    renderer: str = RENDERER,
    diffusion: str = DIFFUSION,
    diffusion_path: str = DIFFUSION_PATH,
    config_file: Path = CONFIG_FILE,
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON instead of a table."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Write into an existing folder morph did not make "
                                                               "(its index.jsonl and contact sheet are replaced)."),
) -> None:
    """Generate one asset per prompt; re-running skips finished rows and retries the rest."""
    from morph.batch import run_batch
    from morph.run import section_config
    from morph.batch.lock import check_batch_folder
    from morph.owned_folder import check_output_path

    check_output_path(out_dir)  # in a second, before plugins import (the claim checks again)
    check_batch_folder(out_dir, overwrite)

    # the batch-wide options are every row's default: a row's own seed wins
    resolve = batch_resolver(config_file, overrides, geom, renderer, diffusion,
                             options={"diffusion_path": diffusion_path, "seed": seed})
    base = resolve([], {})  # a bad batch-wide option fails here, before any row is planned
    executor = None
    if ray_address is not None:
        from morph.batch.ray_executor import RayExecutor

        executor = RayExecutor(ray_address, num_gpus=num_gpus, resources=_json_option(resources, "--resources"),
                               workers=workers, runtime_env=_json_option(runtime_env, "--runtime-env"),
                               device=section_config(base, "run").device)
    summary = run_batch(prompts_file, out_dir, resolve=resolve, executor=executor, retries=retries,
                        score=score, progress=not as_json, overwrite=overwrite,
                        warn=print_warning)
    if as_json:
        typer.echo(json.dumps(summary.as_dict(), indent=2))
    else:
        _print_summary(summary)
    if summary.failed:
        for line in failure_advice(summary, prompts_file):
            err_console.print(line, highlight=False, markup=False, soft_wrap=True)
        raise typer.Exit(1)


def failure_advice(summary, prompts_file: Path) -> list[str]:
    """What to do about the rows that did not finish: an invalid row needs fixing, a failed one another try."""
    total = len(summary.rows)
    invalid = [row for row in summary.rows if row.status == "invalid"]
    failed = [row for row in summary.rows if row.status == "failed"]
    lines = []
    if invalid:
        first = invalid[0]
        error = first.error.strip().splitlines()[0] if first.error.strip() else "invalid"
        lines.append(f"{len(invalid)} of {total} rows are invalid ({error}); fix "
                     f"{'it' if len(invalid) == 1 else 'them'} in {prompts_file}, then run the command again "
                     f"(finished rows are skipped)")
    if failed:
        lines.append(f"{len(failed)} of {total} rows failed; the errors are in {summary.index}. Run the same "
                     f"command again to retry {'it' if len(failed) == 1 else 'them'}")
    return lines


def _json_option(text: str | None, option: str) -> dict | None:
    from morph.errors import ConfigError

    if text is None:
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{option} {text!r} is not JSON ({exc.msg}); e.g. {option} '{{\"CPU\": 4}}'") from exc
    if not isinstance(value, dict):
        raise ConfigError(f"{option} must be a JSON object, not {text!r}")
    return value


def _print_summary(summary) -> None:
    from rich.table import Table

    scored = any(row.score for row in summary.rows)
    table = Table("row", "name", "status", "attempts", "time", *(["MV-CLIP color / shape"] if scored else []),
                  "error", title=escape(f"{summary.out_dir} — {summary.executor}"))
    styles = {"complete": "green", "failed": "red", "invalid": "red"}
    for row in summary.rows:
        status = "skipped" if row.skipped else row.status
        score = [f"{row.score['color']:.2f} / {row.score['shape']:.2f}" if row.score else ""] if scored else []
        error = row.error.strip().splitlines()[0] if row.error.strip() else ""
        table.add_row(str(row.row), escape(row.name), f"[{styles.get(row.status, '')}]{status}[/]", str(row.attempts),
                      f"{row.time_s:.1f} s" if row.time_s else "", *score, escape(error))
    console.print(table)
    counts = summary.counts
    console.print(f"{counts['made']} made, {counts['skipped']} skipped, {counts['failed']} failed "
                  f"in {summary.elapsed_s:.1f} s; contact sheet {summary.contact_sheet}", highlight=False, markup=False)


def register(app: typer.Typer) -> None:
    app.command("batch")(batch_command)
