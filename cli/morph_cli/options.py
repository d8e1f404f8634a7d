"""Options and config layering shared by the commands that run the engine (``run``, ``batch``)."""

from __future__ import annotations

from pathlib import Path

import typer

from morph.dotlist import yaml_quote

GEOM = typer.Option(None, "--geom", help="Geometric prior (default: body).")
RENDERER = typer.Option(None, "--renderer", help="Renderer (default: torch).")
DIFFUSION = typer.Option(None, "--diffusion", help="Diffusion prior (default: mvdream).")
DIFFUSION_PATH = typer.Option(None, "--diffusion-path",
                              help="Local weights (folder or file) or Hub id of the diffusion prior.")
CONFIG_FILE = typer.Option(None, "--config", "-c", help="YAML config file (may use `extends:`).")

# Ray options of the commands that run many prompts (`morph batch`, `morph eval`)
RAY_ADDRESS = typer.Option(None, "--ray", help="Run the prompts on Ray: 'auto', 'ray://HOST:10001' or 'local'.")
NUM_GPUS = typer.Option(None, "--num-gpus-per-task",
                        help="GPUs each Ray worker asks for (default: 1 where the cluster has GPUs "
                             "and run.device is auto or cuda, else 0).")
RESOURCES = typer.Option(None, "--resources", help='Ray resources per worker as JSON, e.g. \'{"CPU": 4}\'.')
WORKERS = typer.Option(None, "--workers", help="Ray workers (default: as many as the cluster fits).")
RUNTIME_ENV = typer.Option(None, "--runtime-env", help="Ray runtime_env of the workers as JSON.")


def quote(value: str | None) -> str | None:
    """Free text (or None) as a dotlist value: see :func:`morph.dotlist.yaml_quote`."""
    return None if value is None else yaml_quote(value)


def resolve_from_options(config_file: Path | None, overrides: list[str] | None, geom: str | None,
                         renderer: str | None, diffusion: str | None, metric: str | None = None,
                         extra: dict | None = None, resume: bool = False):
    """Config layering for --config/--geom/... and KEY=VALUE overrides (``extra``: more dotlist items).

    ``resume``: start from the run folder's own ``config.yaml`` (:func:`morph.run.resume.resume_config`).
    """
    from morph.config import PLUGIN_FLAGS, resolve_config

    dotlist = list(overrides or [])
    for key, value in (extra or {}).items():
        if value is not None:
            dotlist.append(f"{key}={value}")
    plugins = dict(zip(PLUGIN_FLAGS, (geom, renderer, diffusion, metric)))  # section -> plugin name
    if resume:
        from morph.run.resume import resume_config, resume_folder

        folder = resume_folder(resolve_config(config_file, dotlist, plugins=plugins))
        return resume_config(folder, config_file, dotlist, plugins)
    return resolve_config(config_file, dotlist, plugins=plugins)
