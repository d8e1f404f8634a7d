"""``morph eval``: run a prompt set (reusing finished runs), score it and baselines, write Table 5.1."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from ..console import console, err_console, print_notice, print_warning
from ..options import (CONFIG_FILE, DIFFUSION, DIFFUSION_PATH, GEOM, NUM_GPUS, RAY_ADDRESS, RENDERER, RESOURCES,
                       RUNTIME_ENV, WORKERS, batch_resolver)
from .batch import _json_option
from .score import projection_option


def eval_command(
    overrides: list[str] = typer.Argument(None, help="Config overrides KEY=VALUE for every run (and metric.*)."),
    out_dir: Path = typer.Option(..., "--output", "-o", help="Evaluation folder: runs/, grids/, report.json, report.md."),
    prompts_file: Path = typer.Option(None, "--prompts",
                                      help="Prompt set: .txt (one a line) or .csv/.jsonl with prompt and seed columns "
                                           "(default: the geometric prior's own set)."),
    baselines: list[str] = typer.Option(None, "--baseline", "-b",
                                        help="NAME=DIR: another system's meshes (OBJ/GLB/USD), one per prompt, "
                                             "named by the prompt's slug. Repeatable."),
    skip_missing: bool = typer.Option(False, "--skip-missing",
                                      help="Leave out prompts some system has no mesh for (else an error)."),
    name: str = typer.Option("morph", "--name", help="morph's row name in the tables."),
    views: str = typer.Option("ortho", "--views", help="ortho (the thesis' orthographic views, default) or perspective."),
    size: int = typer.Option(224, "--size", help="Render side in pixels of every view (>= 224, CLIP's input)."),
    up: str = typer.Option("y", "--up", help="Up axis of baseline mesh files: y (glTF, most OBJ) or z; USD declares its own."),
    metric: str = typer.Option(None, "--metric", help="Metric plugin (default: mvclip)."),
    model: str = typer.Option(None, "--model", help="Metric model folder (mvclip: a `morph metric export-clip` folder)."),
    ray_address: str = RAY_ADDRESS,
    num_gpus: float = NUM_GPUS,
    resources: str = RESOURCES,
    workers: int = WORKERS,
    runtime_env: str = RUNTIME_ENV,
    retries: int = typer.Option(1, "--retries", help="Extra attempts for a failed run."),
    seed: int = typer.Option(None, "--seed", help="run.seed of every prompt without its own seed column."),
    geom: str = GEOM,
    renderer: str = RENDERER,
    diffusion: str = DIFFUSION,
    diffusion_path: str = DIFFUSION_PATH,
    config_file: Path = CONFIG_FILE,
    as_json: bool = typer.Option(False, "--json", help="Print report.json's table instead of tables."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Write into an existing folder morph did not make "
                                                               "(its report.json, report.md and grids/ are replaced)."),
) -> None:
    """The thesis' evaluation (Table 5.1): run each prompt, score it and each --baseline with MV-CLIP.

    Runs go to OUT/runs/ with morph batch's rules: finished runs are reused, interrupted ones resumed.

    Every system's mesh is rendered front/left/back/right (orthographic), with albedo × shading and textureless.

    Baseline meshes are found as DIR/<slug>.obj|glb|usd… (or DIR/<index>-<slug>.*, DIR/<prompt>.*, or a folder of that name).

    Writes OUT/report.json, OUT/report.md (Table 5.1 and a per-prompt table) and OUT/grids/<row>.png (Fig. 5.2).
    """
    from morph.config import create_plugin
    from morph.run import section_config
    from morph.scoring.baselines import parse_baseline
    from morph.scoring.evaluate import (RUNS_FOLDER, EvaluationSettings, check_inputs, check_output,
                                        check_row_configs, default_prompt_set, run_evaluation)

    projection = projection_option(views)
    parsed = [parse_baseline(text) for text in baselines or []]
    # the options are every row's default: a row's own seed wins
    resolve = batch_resolver(config_file, overrides, geom, renderer, diffusion, metric,
                             options={"diffusion_path": diffusion_path, "seed": seed, "model": model})
    base = resolve([], {})  # a bad option fails here, before any run or model
    if prompts_file is None:
        prompts_file = default_prompt_set(str(base.geometry.name))
        err_console.print(f"prompt set: {escape(str(prompts_file))} (geometry {escape(str(base.geometry.name))}'s own)",
                          highlight=False)
    settings = EvaluationSettings(size=size, projection=projection, up=up, system=name, skip_missing=skip_missing)
    rows, _ = check_inputs(prompts_file, parsed, settings)  # a missing baseline mesh fails before any model loads
    check_output(out_dir, overwrite)  # a folder morph did not make, too
    check_row_configs(rows, out_dir.expanduser().resolve() / RUNS_FOLDER, resolve)  # a bad row too
    executor = None
    if ray_address is not None:
        from morph.batch.ray_executor import RayExecutor

        executor = RayExecutor(ray_address, num_gpus=num_gpus, resources=_json_option(resources, "--resources"),
                               workers=workers, runtime_env=_json_option(runtime_env, "--runtime-env"),
                               device=section_config(base, "run").device)
    scorer, score_renderer = create_plugin(base, "metric"), create_plugin(base, "renderer")
    print_notice(scorer)
    status = _ScoringStatus()
    try:
        result = run_evaluation(prompts_file, out_dir, parsed, scorer, score_renderer, resolve=resolve,
                                executor=executor, retries=retries, settings=settings, progress=not as_json,
                                on_score=status, warn=print_warning, overwrite=overwrite)
    finally:
        status.stop()
    if as_json:
        import json

        typer.echo(json.dumps({"table": result.table, "report": str(result.report_json)}, indent=2))
        return
    _print_table(result)


class _ScoringStatus:
    """A spinner for the scoring stage, started at its first item: the runs before it show
    ``morph batch``'s own progress bar, and rich allows one live display at a time."""

    def __init__(self) -> None:
        self._status = None

    def __call__(self, done: int, total: int, what: str) -> None:
        if self._status is None:
            self._status = err_console.status("scoring")
            self._status.start()
        self._status.update(f"scoring {done + 1}/{total}: {escape(what)}")

    def stop(self) -> None:
        if self._status is not None:
            self._status.stop()


def _print_table(result) -> None:
    from rich.table import Table

    report = result.report
    protocol = report["protocol"]
    table = Table("model", "MV-CLIP color", "MV-CLIP shape", "win ratio color", "win ratio shape",
                  title=escape(f"Table 5.1 — {protocol['prompts']} prompts, {protocol['views']} views, "
                               f"{protocol['size']} px, {protocol['metric']}"))
    for entry in result.table:
        table.add_row(escape(entry["system"]), f"{entry['mean_color']:.2f}", f"{entry['mean_shape']:.2f}",
                      f"{entry['win_ratio_color']:.2f}", f"{entry['win_ratio_shape']:.2f}")
    console.print(table)
    if report["left_out"]:
        err_console.print(f"[yellow]{len(report['left_out'])} prompt(s) left out[/] (a system has no mesh): "
                          + escape(", ".join(e["name"] for e in report["left_out"])), highlight=False)
    console.print(f"report {result.report_md}, {result.report_json}; grids in {result.out_dir / 'grids'}",
                  highlight=False, markup=False)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_command)
