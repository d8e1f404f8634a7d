"""morph-metrics' broadcast hooks (entry point ``morph.hooks: metrics``).

Adds ``morph metric export-clip``: the CLI knows nothing of this plugin, so uninstalling
morph-metrics removes the command. Adds a tiny random-weight CLIP to ``morph dev tiny-models``
(``morph_tiny_models``) and its doctor line (``morph_doctor_checks``). Imports only typer here; the export code (torch,
transformers, onnx) loads when the command runs (``morph --help`` imports this module).
"""

from __future__ import annotations

from morph.hooks import hookimpl


@hookimpl
def morph_register_commands(app) -> None:
    from .commands import metric_app

    app.add_typer(metric_app, name="metric")


@hookimpl
def morph_doctor_checks(config) -> list:
    """Whether the mvclip metric finds its exported CLIP folder (``metric.model``, else the default)."""
    from pathlib import Path

    from morph.doctor import Check

    from .folder import MANIFEST
    from .mvclip import default_model_folder

    configured = str(config.metric.model) if config is not None and "metric" in config else ""
    folder = Path(configured).expanduser() if configured else default_model_folder()
    if (folder / MANIFEST).is_file():
        return [Check("weights: mvclip (ONNX CLIP)", True, f"{folder}")]
    where = f"metric.model={folder}" if configured else f"{folder} (MORPH_CACHE_DIR)"
    return [Check("weights: mvclip (ONNX CLIP)", False, f"no exported CLIP at {where}",
                  f"morph metric export-clip openai/clip-vit-base-patch32 {folder} (with network access once), "
                  "or pass metric.model=FOLDER")]


_EXPORT_MODULES = ("torch", "transformers", "onnx", "onnxscript")


@hookimpl
def morph_tiny_models(folder, seed: int) -> dict:
    """``morph dev tiny-models``: a tiny random-weight CLIP export (``clip-random-weights/``) for trying ``morph score``."""
    import importlib.util
    from pathlib import Path

    missing = [name for name in _EXPORT_MODULES if importlib.util.find_spec(name) is None]
    if missing:
        return {"skipped": f"no tiny CLIP: exporting one needs {', '.join(missing)} "
                           f"(pip install -e 'plugins/metrics[export]')"}
    from .tiny import FOLDER_NAME, write_random_clip

    write_random_clip(Path(folder) / FOLDER_NAME, seed)
    return {"path": FOLDER_NAME,
            "what": "mvclip: a tiny CLIP with RANDOM weights, for trying `morph score` (its scores mean nothing)",
            "use": "morph score RUN_OR_MESH -p PROMPT --model {path}"}
