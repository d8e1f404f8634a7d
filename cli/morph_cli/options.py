"""Options and config layering shared by the commands that run the engine (``run``, ``batch``)."""

from __future__ import annotations

from pathlib import Path

import typer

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


def resolve_from_options(config_file: Path | None, overrides: list[str] | None, geom: str | None,
                         renderer: str | None, diffusion: str | None, metric: str | None = None,
                         options: dict | None = None, resume: bool = False, values: dict | None = None):
    """Config layering for --config/--geom/... and KEY=VALUE overrides.

    ``options``: the command's shorthand options by name (``{"seed": 3, "prompt": "…"}``,
    :data:`morph.config.shorthands.SHORTHANDS`), entering typed above the overrides, so an option
    wins; ``values``: more typed values by config key, on top of those. ``resume``: start from the
    run folder's own ``config.yaml`` (:func:`morph.run.resume.resume_config`).
    """
    from morph.config import PLUGIN_FLAGS, shorthand_values
    from morph.run import resolve_config

    dotlist = list(overrides or [])
    typed = {**shorthand_values(options or {}), **(values or {})}
    plugins = dict(zip(PLUGIN_FLAGS, (geom, renderer, diffusion, metric)))  # section -> plugin name
    if resume:
        from morph.run.resume import resume_config, resume_folder

        folder = resume_folder(resolve_config(config_file, dotlist, plugins=plugins, values=typed))
        return resume_config(folder, config_file, dotlist, plugins, values=typed)
    return resolve_config(config_file, dotlist, plugins=plugins, values=typed)


def batch_resolver(config_file: Path | None, overrides: list[str] | None, geom: str | None, renderer: str | None,
                   diffusion: str | None, metric: str | None = None, options: dict | None = None):
    """The ``resolve(dotlist, values)`` of ``morph batch`` and ``morph eval`` (:data:`morph.batch.plan.Resolve`).

    The batch-wide options (``--seed``, ``--diffusion-path``…) are every row's default: a row that
    sets the same key (a ``seed`` column) keeps its own, whichever way it set it.
    """
    from morph.config import shorthand_values
    from morph.config.text import split_dotlist

    batch_wide = shorthand_values(options or {})

    def resolve(row_dotlist: list[str], row_values: dict):
        # the config's own reading of KEY=VALUE (a malformed item fails here with its message)
        own = {key for key, _ in split_dotlist(row_dotlist)} | set(row_values)
        typed = {**{key: value for key, value in batch_wide.items() if key not in own}, **row_values}
        return resolve_from_options(config_file, list(overrides or []) + list(row_dotlist), geom, renderer,
                                    diffusion, metric, values=typed)

    return resolve
