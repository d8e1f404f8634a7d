"""``morph run``: optimise a prior's coefficients and an albedo field, then write the run folder.

    run(config) ─► folder checks ─► session (plugins, objective, state) ─► config.yaml, plugins.lock.json
        ─► steps (log.jsonl, progress, preview/ sheets, checkpoint.pt) ─► bake textures, turntable
        ─► write_run_outputs (OBJ+MTL, textures, GLB, USD, coefficients.json, field.pt, …, run.json last)

Defaults are the thesis recipe (§5.1; see ``morph.run.config``, ``morph.sds`` and docs/architecture.md). Long runs:

* a step with a non-finite loss or gradient is skipped and counted, never applied; after
  ``run.max_consecutive_skipped`` skipped steps in a row the run stops with ``RunError``;
* ``checkpoint.pt`` is written every ``run.checkpoint_every`` steps, after the last step and on
  Ctrl-C (the step in progress is finished first; a second Ctrl-C stops at once, keeping the
  last checkpoint: ``morph.interrupts``), then ``Interrupted`` goes on to the CLI (exit code 130);
* ``resume=True`` continues from the checkpoint with every random state restored, so on the CPU
  the result is bit-identical to a run that was never interrupted; the config must match the
  one the run started with, except the keys in ``RESUMABLE_KEYS`` (e.g. ``optim.iterations``,
  so a finished run kept with ``run.keep_checkpoint=true`` can be extended);
* an existing run folder is refused unless ``overwrite`` (which deletes only a folder morph
  marked as a run folder and holding nothing but run files: ``morph.owned_folder``) or ``resume``.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import torch
from omegaconf import DictConfig

from ..atomic import FULL_MARGIN, disk_is_full, free_bytes, write_json, write_text
from ..config import to_yaml
from ..errors import CheckpointError, ConfigError, DiskFullError, OutputExistsError, RunError
from ..hooks import get_plugin_manager
from ..interrupts import Interrupted, stop_point
from ..kernels import check_selection, kernel_selection
from ..owned_folder import LOCK_NAME, check_replaceable, claim_folder, is_occupied, mark_folder, remove_owned_folder
from ..render.bake import bake_textures
from ..render.turntable import turntable_sheet
from ..threads import configure_threads
from .checkpoint import CHECKPOINT_NAME, Checkpoint, load_checkpoint, save_checkpoint
from .folder import RUN_FOLDER, RUN_MARKER, output_folder
from .writer import diffusion_weight_sources, plugins_lock, write_run_outputs
from .preview import write_preview
from .progress import run_progress
from .randomness import capture, deterministic_algorithms, restore, wants_determinism
from .resolve import section_config
from .resume import changed_keys
from .session import PluginFactory, RunSession, build_session, resolve_device
from .step import optimisation_step
from .steplog import StepLog
from .wear import export_view

__all__ = ["run", "RUN_FILES", "StepObserver", "refuse_resume_and_overwrite"]

#: ``observer(session, steps_done, record)``, called after every step (see ``run``)
StepObserver = Callable[[RunSession, int, dict], Any]

#: top-level names a run folder may hold (``outputs.RUN_FOLDER`` is the rule ``--overwrite`` follows)
RUN_FILES = frozenset(path.split("/")[0] for path in RUN_FOLDER.patterns)


def _console():
    from rich.console import Console

    return Console(stderr=True, highlight=False, markup=False, soft_wrap=True)  # paths and prompts literally, whole


def refuse_resume_and_overwrite(folder: Path | str | None) -> None:
    """``--resume`` with ``--overwrite``: one keeps the folder's work, the other deletes it; refuse both together."""
    shown = str(folder) if folder else "the -o folder"
    raise ConfigError(f"--resume and --overwrite contradict each other: --resume continues the run in {shown}, "
                      f"--overwrite deletes it and starts again; pass only one of them")


def _check_resumable(checkpoint: Checkpoint, config: DictConfig, folder: Path) -> None:
    from ..config.text import read_yaml_literal

    changed = changed_keys(read_yaml_literal(checkpoint.config_yaml, f"{folder}/checkpoint.pt"), config)
    if changed:
        shown = "; ".join(f"{key}: {old!r} -> {new!r}" for key, old, new in changed[:5])
        more = f" (and {len(changed) - 5} more)" if len(changed) > 5 else ""
        raise ConfigError(f"cannot resume {folder}: its config differs from the one it started with in {shown}{more}. "
                          f"Resume with its own settings: `morph run --resume -o {folder}`")


def _plan(folder: Path, config: DictConfig, resume: bool, overwrite: bool) -> tuple[Checkpoint | None, bool]:
    """(checkpoint to resume from or None, whether the folder must be cleared first)."""
    occupied = is_occupied(folder)  # the claim's own lock file does not count
    if resume and not occupied:
        raise CheckpointError(f"nothing to resume: {folder} does not exist (or is empty); check -o, or drop "
                              f"--resume to start a new run")
    if resume and (folder / CHECKPOINT_NAME).is_file():
        checkpoint = load_checkpoint(folder)
        _check_resumable(checkpoint, config, folder)
        return checkpoint, False
    if resume and occupied and not overwrite:
        if (folder / RUN_MARKER).is_file():
            raise CheckpointError(f"{folder} is a finished run without a checkpoint (run.keep_checkpoint=false); "
                                  f"nothing to resume — pass --overwrite to run it again")
        raise CheckpointError(f"{folder} has no {CHECKPOINT_NAME} (the run stopped before its first checkpoint); "
                              f"pass --overwrite to start it again")
    if occupied and not overwrite:
        raise OutputExistsError(_occupied_advice(folder))
    if occupied:
        check_replaceable(folder, RUN_FOLDER)
    return None, occupied


@contextlib.contextmanager
def _full_disk_fix(folder: Path):
    """A full disk anywhere in a run (outputs, checkpoint, ``log.jsonl``) says how to go on from there."""
    try:
        yield
    except DiskFullError as exc:
        raise exc.with_fix(_after_full_disk(folder)) from exc
    except OSError as exc:  # the streamed log.jsonl: not an atomic write
        if not disk_is_full(exc, folder):
            raise
        raise DiskFullError(exc.filename or folder, FULL_MARGIN, free_bytes(folder), _after_full_disk(folder),
                            estimated=False) from exc


def _after_full_disk(folder: Path) -> str:
    if (folder / CHECKPOINT_NAME).is_file():
        return (f"free some space, then continue the run with `morph run --resume -o {folder}` "
                f"(its last checkpoint is intact)")
    return "free some space, then start the run again with --overwrite"


def _occupied_advice(folder: Path) -> str:
    """Why ``-o folder`` is refused, suggesting only what morph will then accept."""
    from ..owned_folder import marker_kind

    kind = marker_kind(folder, RUN_FOLDER)  # a file was refused before (``check_output_path``)
    if kind is None:
        shown = ", ".join(sorted(p.name for p in folder.iterdir() if p.name != LOCK_NAME)[:3])
        return (f"-o {folder} is a folder morph did not make (it holds {shown}); morph writes only into a new "
                f"folder or a run folder: choose another -o")
    if kind != RUN_FOLDER.name:
        return f"-o {folder} is a morph {kind!r} folder, not a run folder; choose another -o"
    if (folder / CHECKPOINT_NAME).is_file():
        return (f"run folder {folder} exists; pass --resume to continue it, --overwrite to start again, or choose "
                f"another -o")
    if (folder / RUN_MARKER).is_file():
        return (f"run folder {folder} holds a finished run; pass --overwrite to make it again, or choose another -o "
                f"(it has no {CHECKPOINT_NAME} to resume: run.keep_checkpoint=false)")
    return (f"run folder {folder} holds a run that stopped before its first checkpoint; pass --overwrite to start it "
            f"again, or choose another -o")


@dataclass
class _Counters:
    """Where a run stands between steps: steps done, skipped in total and in a row."""

    step: int = 0
    skipped: int = 0
    consecutive: int = 0
    saved: int | None = None  # the step of the last checkpoint in the folder (None: none yet)

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint | None) -> "_Counters":
        if checkpoint is None:
            return cls()
        return cls(checkpoint.step, checkpoint.skipped, checkpoint.consecutive_skipped, checkpoint.step)

    def count(self, skipped: bool) -> None:
        self.step += 1
        self.skipped += skipped
        self.consecutive = self.consecutive + 1 if skipped else 0


def _save(session: RunSession, folder: Path, counters: _Counters) -> Path:
    path = _write_checkpoint(session, folder, counters)
    counters.saved = counters.step
    return path


def _write_checkpoint(session: RunSession, folder: Path, counters: _Counters) -> Path:
    return save_checkpoint(folder, Checkpoint(step=counters.step, skipped=counters.skipped,
                                              consecutive_skipped=counters.consecutive,
                                              config_yaml=to_yaml(session.config),
                                              state=session.state.state_dict(), random=capture(session.generators)))


def _record(step: int, outcome, skipped_total: int, seconds: float) -> dict:
    t = outcome.t[0] if outcome.t and len(set(outcome.t)) == 1 else outcome.t
    return {"step": step, "loss": outcome.loss, "t": t, "grad_norm_uncond": outcome.grad_norm_uncond,
            "grad_norm_cond": outcome.grad_norm_cond, "resolution": outcome.resolution,
            "skipped": outcome.skipped, "skipped_total": skipped_total, "seconds": round(seconds, 4),
            "sigma_z": [round(v, 6) for v in getattr(outcome, "sigma_z", [])]}


def _between_steps(session: RunSession, folder: Path, counters: _Counters) -> None:
    """Give up on a run that only skips; write the periodic checkpoint and preview."""
    run_config, total = session.run, session.optim.iterations
    if counters.consecutive >= run_config.max_consecutive_skipped:
        path = _save(session, folder, counters)
        raise RunError(f"the last {counters.consecutive} steps all had a non-finite loss or gradient and were "
                       f"skipped; lower the learning rates (optim.lr_*) or check the prior and the diffusion "
                       f"model (checkpoint: {path})")
    every = run_config.checkpoint_every
    if every > 0 and counters.step % every == 0 and counters.step < total:
        _save(session, folder, counters)
    every = run_config.preview_every
    if every > 0 and counters.step % every == 0:
        write_preview(session, folder, counters.step, run_config.preview_resolution)


def _kept_line(folder: Path, counters: _Counters, total: int, hint: str, stage: str) -> str:
    """What a second Ctrl-C keeps of a run: its last checkpoint (when it has one) and how to go on."""
    if counters.saved is None:
        return (f"stopped at once {stage}; the run had no checkpoint yet, nothing to resume: start it again "
                f"with --overwrite")
    return (f"stopped at once {stage}; kept: {folder / CHECKPOINT_NAME} (step {counters.saved}/{total}). "
            f"Continue with: {hint}")


def _optimise(session: RunSession, folder: Path, counters: _Counters, progress: bool,
              observers: Sequence[StepObserver] = (), hint: str = "") -> None:
    """Run the steps from ``counters.step`` to ``optim.iterations``, logging and checkpointing.

    ``hint``: the command a Ctrl-C message tells the user to continue with. The first Ctrl-C
    finishes the step in progress, checkpoints and raises ``Interrupted``; a second one stops at
    once, keeping the last checkpoint written (``morph.interrupts``).
    """
    run_config, total = session.run, session.optim.iterations
    hook = get_plugin_manager().hook
    label = (run_config.prompt or run_config.objective)[:40]
    notice = lambda: _console().print("stopping after this step (Ctrl-C again to stop now)…")  # noqa: E731
    kept = lambda: _kept_line(folder, counters, total, hint, f"in step {counters.step + 1}/{total}")  # noqa: E731
    with StepLog(folder, keep_before=counters.step) as log, \
            run_progress(total, counters.step, label, enabled=progress) as bar, stop_point(notice, kept) as stop:
        asked = False  # a hook or an observer raised KeyboardInterrupt (after a complete step)
        while counters.step < total:
            if stop.requested or asked:
                path = _save(session, folder, counters)
                raise Interrupted(f"interrupted after step {counters.step}/{total}; checkpoint {path}. "
                                  f"Continue with: {hint}")
            began = time.perf_counter()
            outcome = optimisation_step(session, counters.step)
            counters.count(outcome.skipped)
            record = _record(counters.step - 1, outcome, counters.skipped, time.perf_counter() - began)
            log.write(record)
            try:
                hook.morph_on_step(step=counters.step - 1, record=record)
                for observer in observers:
                    observer(session, counters.step, record)
            except KeyboardInterrupt:
                asked = True
            bar.update(counters.step, None if outcome.skipped else outcome.loss, counters.skipped)
            _between_steps(session, folder, counters)
        every = run_config.preview_every
        if 0 < total < every:  # a run shorter than the preview interval still gets one sheet, of its end
            write_preview(session, folder, total, run_config.preview_resolution)
        _save(session, folder, counters)


@torch.no_grad()
def _finish(session: RunSession, folder: Path, keep_checkpoint: bool) -> Path:
    """Bake the field into textures, draw the turntable and write every output (run.json last)."""
    config, state = session.config, session.state
    coefficients = state.coefficients()
    verts_world = session.prior_vertices(coefficients)
    # the textures cover what is exported (export.hidden_body=keep: the hidden body polygons too; their
    # vertices are the drawn mesh's, so one shape serves both); the turntable shows what was drawn
    exported = export_view(session.prior, config)
    textures = bake_textures(exported.topology, verts_world, state.field, session.run.texture_resolution,
                             session.renderer, padding=session.run.texture_padding)
    sheet = turntable_sheet(verts_world, session.prior.topology, session.renderer, albedo=state.field,
                            size=session.run.turntable_resolution)
    field_state = {key: value.detach().cpu() for key, value in state.field.state_dict().items()}
    return write_run_outputs(folder, exported, coefficients[0].cpu(), state.z[0].detach().cpu(), textures,
                             field_state, config,
                             plugins_lock(config, diffusion_weight_sources(session.objective)), sheet, prior_name=str(config.geometry.name),
                             provenance=_prompts_sent(session) or None,
                             unrecorded=() if keep_checkpoint else (CHECKPOINT_NAME,), renderer=session.renderer)


def _prompts_sent(session: RunSession) -> dict:
    """The texts the diffusion prior was given (empty for objectives without text); ``prompts_cut``:
    the notes on texts its text encoder read only in part (so a batch row's run.json has them too)."""
    conditioning = getattr(session.objective, "conditioning", None)
    if conditioning is None:
        return {}
    cut = conditioning.too_long()
    return {**conditioning.sent(), **({"prompts_cut": cut} if cut else {})}


def _announce_prompts(session: RunSession) -> None:
    """Print, literally (no rich markup), what the text encoder gets: the templated prompt and the negative."""
    sent = _prompts_sent(session)
    if not sent:
        return
    console = _console()
    console.print(f"prompt sent: {sent['prompt_sent']}", markup=False, soft_wrap=True)
    console.print(f"negative prompt sent: {sent['negative_prompt_sent']}", markup=False, soft_wrap=True)
    for direction, text in sent.get("view_prompts_sent", {}).items():
        console.print(f"  {direction} views: {text}", markup=False, soft_wrap=True)
    for line in sent.get("prompts_cut", ()):  # the objective's own notes (Objective declares no conditioning)
        console.print(f"note: {line}", markup=False, soft_wrap=True)


def _announce_compilation(session: RunSession) -> None:
    """On the CPU, say that the first step compiles the numba kernels (first run after an install only)."""
    if session.device.type != "cpu":
        return
    from ..kernels import compile_cache

    missing = compile_cache.uncached_kernels()
    if missing:
        _console().print(f"compiling {len(missing)} CPU kernels with numba before the first step (first run after "
                         f"an install only, about {len(missing)} s; cached for later runs)", markup=False)


def run(config: DictConfig, resume: bool = False, overwrite: bool = False, progress: bool = True,
        plugin_factory: PluginFactory | None = None, observers: Sequence[StepObserver] = (),
        resume_hint: str | None = None) -> Path:
    """Run the optimisation described by ``config`` (a resolved config) and return the run folder.

    ``plugin_factory(config, section)`` replaces :func:`morph.config.create_plugin` (e.g. a cache
    that keeps loaded weights between the runs of one batch worker).
    ``observers``: each is called after every step as ``observer(session, steps_done, record)``
    (``record``: the step's ``log.jsonl`` line), e.g. the live view of ``morph run --view``.
    ``resume_hint``: the command a Ctrl-C message names (default ``morph run --resume -o FOLDER``).

    Raises ``OutputExistsError`` for an existing folder without ``resume``/``overwrite``,
    ``CheckpointError``/``ConfigError`` when a resume is impossible, ``RunError`` when every step
    keeps failing, and ``Interrupted`` (a ``KeyboardInterrupt``) after checkpointing on Ctrl-C.
    """
    folder = output_folder(config)
    if resume and overwrite:
        refuse_resume_and_overwrite(folder)
    run_config = section_config(config, "run")  # typed: ints are ints, at the point of use
    deterministic = wants_determinism(run_config.deterministic, resolve_device(run_config.device))
    check_selection(run_config.kernels)
    if folder.exists() and not folder.is_dir():
        check_replaceable(folder, RUN_FOLDER)  # a file: refused before a lock is tried inside it
    with claim_folder(folder, "morph run"), _full_disk_fix(folder):  # one writer, before models load
        checkpoint, clear = _plan(folder, config, resume, overwrite)
        configure_threads(run_config.threads)
        session = build_session(config, plugin_factory)
        if progress:
            _announce_prompts(session)
            _announce_compilation(session)
        if clear:
            remove_owned_folder(folder, RUN_FOLDER)
        mark_folder(folder, RUN_FOLDER)  # first, so that a half-written run can be replaced with --overwrite
        (folder / RUN_MARKER).unlink(missing_ok=True)  # a resumed (extended) run is incomplete until it is written
        write_text(folder / "config.yaml", to_yaml(config))
        write_json(folder / "plugins.lock.json", plugins_lock(config, diffusion_weight_sources(session.objective)))
        if checkpoint is not None:
            session.state.load_state_dict(checkpoint.state)
            restore(session.generators, checkpoint.random)
            if progress:
                _console().print(f"resuming {folder} from step {checkpoint.step}/{session.optim.iterations} "
                                 f"({CHECKPOINT_NAME})")
        counters = _Counters.from_checkpoint(checkpoint)
        hint = resume_hint or f"morph run --resume -o {folder}"
        with deterministic_algorithms(deterministic), kernel_selection(run_config.kernels):
            _optimise(session, folder, counters, progress, observers, hint)
            finishing = lambda: _console().print("writing the outputs first (Ctrl-C again to stop now)…")  # noqa: E731
            kept = lambda: _kept_line(folder, counters, counters.step, hint, "while writing the outputs")  # noqa: E731
            with stop_point(finishing, kept):  # the steps are done: the outputs are written whole
                _finish(session, folder, keep_checkpoint=run_config.keep_checkpoint)
        if not run_config.keep_checkpoint:
            (folder / CHECKPOINT_NAME).unlink(missing_ok=True)
    if progress:
        _console().print(f"{counters.step} steps, {counters.skipped} skipped (non-finite gradient); "
                         f"outputs in {folder}")
    return folder
