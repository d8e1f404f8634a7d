"""``morph eval``: the thesis' evaluation protocol (§5.2, §5.3, Table 5.1, Fig. 5.2) as one call.

    result = run_evaluation("prompts.csv", "eval/", baselines=[Baseline("mvdream", Path("meshes/mvdream"))],
                            metric=metric, renderer=renderer, resolve=resolve)

1. The prompt set (a ``morph batch`` prompts file: one prompt a line, or a CSV/JSONL table with
   ``prompt`` and ``seed`` columns; :func:`default_prompt_set` gives a geometric prior's own) is
   run with :func:`morph.batch.run_batch` into ``OUT/runs/``, so finished runs are reused,
   interrupted ones resumed and failed ones retried, exactly as ``morph batch`` does (on Ray
   with a ``RayExecutor``).
2. Every baseline's mesh for every prompt is found by the naming rule of :mod:`.baselines`
   before anything runs, so a missing mesh is reported in seconds, not after the runs.
3. Every system's mesh for every prompt is rendered from the front, left, back and right
   (orthographic by default), with albedo × shading ("color") and textureless ("shape"), and
   scored by the metric (MV-CLIP, Eq. 5.5) against the prompt as written in the set (not the
   prior's template).
4. ``OUT/report.json``, ``OUT/report.md`` (Table 5.1 and a per-prompt table, :mod:`.report`)
   and ``OUT/grids/<row name>.png`` (Fig. 5.2's layout, :mod:`.grid`) are built aside and moved
   into place together (:func:`morph.atomic.replace_together`): a re-score that fails or is
   interrupted leaves the previous report, grids and all, never a mix of the two.

``OUT`` is claimed and marked as an ``evaluation`` folder; one morph did not make is refused
without ``overwrite`` (:func:`morph.owned_folder.claim_output_folder`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import json

from ..atomic import finish_interrupted_swaps, replace_together, write_json, write_text
from ..batch.plan import Resolve, row_layers
from ..batch.prompts import BatchRow, read_prompts
from ..errors import EvaluationError
from ..interrupts import stop_point
from ..owned_folder import FolderKind, check_output_folder, claim_output_folder
from .baselines import Baseline, find_baseline_meshes, missing_message
from ..io.mesh_file import check_up
from .grid import VIEW_NAMES, GridRow, write_comparison_grid
from .report import KINDS, evaluation_table, prompt_winners, report_markdown
from .score import DEFAULT_PROJECTION, MIN_SIZE, check_size, load_scoring_input, render_color_and_shape, score_pair

__all__ = ["EvaluationSettings", "EvaluationResult", "check_inputs", "check_row_configs", "run_evaluation",
           "default_prompt_set", "RUNS_FOLDER", "REPORT_JSON", "REPORT_MD", "GRIDS_FOLDER", "EVALUATION_FOLDER",
           "check_output"]

RUNS_FOLDER, GRIDS_FOLDER = "runs", "grids"
REPORT_JSON, REPORT_MD = "report.json", "report.md"
_OUTPUTS = f"{REPORT_JSON}, {REPORT_MD}, {GRIDS_FOLDER}/ and {RUNS_FOLDER}/"


def _is_report(path: Path) -> bool:
    """Whether ``path`` reads as a report.json an earlier morph eval wrote."""
    report = json.loads(path.read_text(encoding="utf-8"))
    return isinstance(report, dict) and {"protocol", "systems", "table"} <= set(report)


#: an eval's OUT folder; folders from before markers count when their report.json is morph's
EVALUATION_FOLDER = FolderKind("evaluation", ("**",), legacy_proof=REPORT_JSON, what="evaluation folder",
                               legacy_test=_is_report)


def check_output(out_dir: str | Path, overwrite: bool = False) -> None:
    """Refuse at once an ``OUT`` that morph did not make (without ``overwrite``); see :func:`run_evaluation`."""
    check_output_folder(out_dir, EVALUATION_FOLDER, overwrite, _OUTPUTS)


@dataclass(frozen=True)
class EvaluationSettings:
    """How meshes are rendered and named in the report.

    ``size``: render side in pixels (>= 224, CLIP's input); ``projection``: "orthographic" (the
    thesis) or "perspective"; ``up``: up axis of baseline mesh files without one ("y": glTF and
    most OBJ, "z"); ``system``: morph's name in the tables; ``skip_missing``: leave out the
    prompts some system has no mesh for (else that is an error).
    """

    size: int = MIN_SIZE
    projection: str = DEFAULT_PROJECTION
    up: str = "y"
    system: str = "morph"
    skip_missing: bool = False


@dataclass
class EvaluationResult:
    """What :func:`run_evaluation` wrote: the report's paths and its content (as in report.json)."""

    out_dir: Path
    report: dict
    report_json: Path
    report_md: Path
    grids: list[Path] = field(default_factory=list)

    @property
    def table(self) -> list[dict]:
        return self.report["table"]


def default_prompt_set(geometry: str) -> Path:
    """A geometric prior's own evaluation prompts (its class attribute ``eval_prompts``)."""
    from ..registry import get_plugin_class

    cls = get_plugin_class("geometry", geometry)
    path = getattr(cls, "eval_prompts", None)
    if not path or not Path(path).is_file():
        raise EvaluationError(f"geometry {geometry!r} ships no evaluation prompt set; pass a prompts file "
                              f"(one prompt a line, or a CSV with prompt,seed columns): morph eval PROMPTS.csv")
    return Path(path)


def _seed(row: BatchRow, folder: Path, resolve: Resolve) -> int | None:
    """The row's resolved ``run.seed`` (None for a row whose configuration does not resolve)."""
    from ..run import section_config
    from ..errors import MorphError

    try:
        return section_config(resolve(*row_layers(row, folder)), "run").seed
    except MorphError:
        return None


def _metric_model(metric: Any) -> str:
    model = getattr(getattr(metric, "config", None), "model", None)
    return str(model) if model else "its default model"


def check_inputs(prompts_file: str | Path, baselines: Sequence[Baseline],
                 settings: EvaluationSettings = EvaluationSettings()) -> tuple[list[BatchRow], dict]:
    """The checks that need no model: the prompt set, the settings, every baseline's mesh per prompt.

    Returns (rows, {baseline: {row index: path or None}}); raises ``EvaluationError`` for a missing
    mesh unless ``settings.skip_missing``. :func:`run_evaluation` calls it first; a command may call
    it before loading the metric, so that such a mistake costs seconds.
    """
    check_size(settings.size)
    check_up(settings.up)
    rows = read_prompts(prompts_file)
    if settings.system in [b.name for b in baselines]:
        raise EvaluationError(f"baseline name {settings.system!r} is morph's own; rename the baseline or pass "
                              f"--name for morph's row")
    meshes = find_baseline_meshes(baselines, rows)
    message = missing_message(baselines, meshes, rows)
    if message and not settings.skip_missing:
        raise EvaluationError(message)
    return rows, meshes


def _failed_runs_message(summary, total: int) -> str:
    failed = [o for o in summary.rows if o.status != "complete"]
    first = failed[0]
    reason = first.error.strip().splitlines()[0] if first.error.strip() else first.status
    return (f"{len(failed)} of {total} runs did not finish (first: {first.name}: {reason}); the errors are in "
            f"{summary.index}. Run the same command again to retry them, or pass --skip-missing to evaluate the rest")


class _Counter:
    """Counts scored meshes and reports each start to ``on_score(done, total, what)``."""

    def __init__(self, total: int, on_score: Callable[[int, int, str], None] | None) -> None:
        self.total, self.done, self.on_score = total, 0, on_score

    def start(self, what: str) -> None:
        if self.on_score is not None:
            self.on_score(self.done, self.total, what)
        self.done += 1


def _score_prompt(row: BatchRow, systems: Sequence[str], paths: dict, metric: Any, renderer: Any,
                  settings: EvaluationSettings, out_dir: Path, counter: _Counter) -> tuple[list[dict], Path]:
    """Every system's mesh for one prompt rendered and scored; its Fig. 5.2 grid written under ``out_dir``."""
    grid_rows, row_scores = [], []
    for system in systems:
        path = paths[system][row.index]
        if path is None:
            grid_rows.append(GridRow(system, None, None))
            continue
        counter.start(f"{system}: {row.prompt}")
        item = load_scoring_input(path, up=settings.up)
        color, shape = render_color_and_shape(item, renderer, settings.size, settings.projection)
        pair = score_pair(metric, color, shape, row.prompt)
        grid_rows.append(GridRow(system, color, shape, pair))
        row_scores.append({"system": system, "path": str(path), "kind": item.kind, "albedo": item.albedo, **pair})
    grid = write_comparison_grid(out_dir / GRIDS_FOLDER / f"{row.name}.png", row.prompt, grid_rows, settings.size)
    return row_scores, grid


def _scoring_stop_point(runs_dir: Path, finished: int):
    """Ctrl-C while scoring: the runs are kept; the report is swapped in only whole, at the end."""
    def kept() -> str:
        return (f"stopped at once while scoring; kept: the {finished} finished runs in {runs_dir}; a new "
                f"{REPORT_JSON} and {REPORT_MD} not written (an earlier report is kept whole). Continue with: the "
                f"same `morph eval` command again (it reuses the runs)")

    return stop_point(lambda: print("stopping after this mesh (Ctrl-C again to stop now)…", file=sys.stderr,
                                    flush=True), kept)


def check_row_configs(rows: Sequence[BatchRow], runs_dir: Path, resolve: Resolve) -> None:
    """``EvaluationError`` naming every row whose configuration does not resolve (an unknown key, a wrong
    type), before the first run: a bad row found after the runs would cost them all."""
    from ..errors import MorphError

    bad = []
    for row in rows:
        try:
            resolve(*row_layers(row, runs_dir / row.name))
        except MorphError as exc:
            # the row's columns reach the config as overrides: name the row, not "command-line overrides"
            bad.append(f"{row.source or f'row {row.index}'}: {str(exc).replace(' in command-line overrides', '')}")
    if bad:
        more = f" (and {len(bad) - 3} more rows)" if len(bad) > 3 else ""
        raise EvaluationError(f"{len(bad)} prompt row(s) have a bad configuration: {'; '.join(bad[:3])}{more}; fix "
                              f"the row's columns in the prompts file (nothing was run)")


def run_evaluation(prompts_file: str | Path, out_dir: str | Path, baselines: Sequence[Baseline], metric: Any,
                   renderer: Any, *, resolve: Resolve, executor: Any = None, retries: int = 1,
                   settings: EvaluationSettings = EvaluationSettings(), progress: bool = True,
                   on_score: Callable[[int, int, str], None] | None = None,
                   warn: Callable[[str], None] | None = None, overwrite: bool = False) -> EvaluationResult:
    """Run, score and report; see the module docstring. ``on_score(done, total, what)`` reports progress;
    ``warn`` shows a warning about the prompts file (repeated prompts), as ``run_batch``'s does.

    ``overwrite``: write into an existing ``out_dir`` morph did not make (the report's files are
    replaced, other files kept); without it such a folder is an ``OutputExistsError``.
    """
    prompts_file = Path(prompts_file)
    rows, meshes = check_inputs(prompts_file, baselines, settings)
    out_dir = Path(out_dir).expanduser().resolve()
    with claim_output_folder(out_dir, EVALUATION_FOLDER, overwrite, "morph eval", _OUTPUTS):
        finish_interrupted_swaps(out_dir)  # a report a killed eval was moving into place: whole again first
        report = _evaluate(prompts_file, out_dir, rows, meshes, baselines, metric, renderer, resolve, executor,
                           retries, settings, progress, on_score, warn, overwrite)
    entries = sorted(report["prompts"] + report["left_out"], key=lambda entry: entry["row"])
    return EvaluationResult(out_dir, report, out_dir / REPORT_JSON, out_dir / REPORT_MD,
                            [out_dir / entry["grid"] for entry in entries])


def _evaluate(prompts_file: Path, out_dir: Path, rows: list[BatchRow], meshes: dict, baselines: Sequence[Baseline],
              metric: Any, renderer: Any, resolve: Resolve, executor: Any, retries: int,
              settings: EvaluationSettings, progress: bool, on_score: Callable[[int, int, str], None] | None,
              warn: Callable[[str], None] | None, overwrite: bool) -> dict:
    """The runs, then the report built aside and swapped in whole; returns report.json's content."""
    from ..batch import run_batch

    systems = [b.name for b in baselines] + [settings.system]
    runs_dir = out_dir / RUNS_FOLDER
    check_row_configs(rows, runs_dir, resolve)
    summary = run_batch(prompts_file, runs_dir, resolve=resolve, executor=executor, retries=retries,
                        progress=progress, warn=warn, command="morph eval", overwrite=overwrite)
    finished = {outcome.row: Path(outcome.output) for outcome in summary.rows if outcome.status == "complete"}
    if len(finished) < len(rows) and not settings.skip_missing:
        raise EvaluationError(_failed_runs_message(summary, len(rows)))

    paths = {name: dict(found) for name, found in meshes.items()}
    paths[settings.system] = {row.index: finished.get(row.index) for row in rows}
    counter = _Counter(sum(p is not None for found in paths.values() for p in found.values()), on_score)
    # the report is built aside and swapped in whole: a Ctrl-C while scoring leaves an earlier report as it was
    with replace_together(out_dir) as aside, _scoring_stop_point(runs_dir, len(finished)) as stop:
        report = _score_and_report(prompts_file, rows, systems, paths, metric, renderer, settings, aside, counter,
                                   runs_dir, resolve, summary, stop)
    return report


def _score_and_report(prompts_file: Path, rows: list[BatchRow], systems: list[str], paths: dict, metric: Any,
                      renderer: Any, settings: EvaluationSettings, aside: Path, counter: _Counter, runs_dir: Path,
                      resolve: Resolve, summary, stop) -> dict:
    """Score every prompt and write the grids and both reports into ``aside`` (paths in the report are relative)."""
    prompts, left_out, scores = [], [], []
    for row in rows:
        stop.check(f"interrupted while scoring; kept: the {len(summary.rows)} runs in {runs_dir}; a new {REPORT_JSON} "
                   f"and {REPORT_MD} not written (an earlier report is kept whole). Continue with: the same "
                   f"`morph eval` command again (it reuses the runs and scores them again)")
        row_scores, grid = _score_prompt(row, systems, paths, metric, renderer, settings, aside, counter)
        missing = [s for s in systems if paths[s][row.index] is None]
        entry = {"row": row.index, "name": row.name, "prompt": row.prompt,
                 "seed": _seed(row, runs_dir / row.name, resolve), "scores": row_scores,
                 "grid": str(grid.relative_to(aside))}
        if missing:
            left_out.append({**entry, "missing": missing})
            continue
        entry.update({f"best_{kind}": prompt_winners(row_scores, kind) for kind in KINDS})
        prompts.append(entry)
        scores += [{**s, "row": row.index, "name": row.name, "prompt": row.prompt} for s in row_scores]
    if not prompts:
        raise EvaluationError(f"no prompt of {prompts_file} has a mesh from every system ({', '.join(systems)}); "
                              f"nothing to compare")

    protocol = {"prompt_set": str(prompts_file), "prompts": len(prompts), "views": settings.projection,
                "view_names": list(VIEW_NAMES), "size": settings.size,
                "color": "albedo × shading", "shape": "textureless shading",
                "metric": str(getattr(metric, "name", type(metric).__name__)), "metric_model": _metric_model(metric),
                "logit_scale": getattr(metric, "logit_scale", None),
                "renderer": str(getattr(renderer, "name", type(renderer).__name__)), "up": settings.up}
    table = evaluation_table(scores, systems)
    report = {"protocol": protocol, "systems": systems, "table": table, "prompts": prompts, "left_out": left_out,
              "runs": {"folder": str(runs_dir), **summary.counts}}
    write_json(aside / REPORT_JSON, report)
    write_text(aside / REPORT_MD, report_markdown(protocol, table, prompts, left_out))
    return report
