"""morph-metrics' broadcast hooks (entry point ``morph.hooks: metrics``).

Adds ``morph metric export-clip``: the CLI knows nothing of this plugin, so uninstalling
morph-metrics removes the command. Imports only typer here; the export code (torch,
transformers, onnx) loads when the command runs (``morph --help`` imports this module).
"""

from __future__ import annotations

from morph.hooks import hookimpl


@hookimpl
def morph_register_commands(app) -> None:
    from .commands import metric_app

    app.add_typer(metric_app, name="metric")


@hookimpl
def morph_doctor_checks() -> list:
    """Whether the mvclip metric finds its exported CLIP folder (the default one)."""
    from morph.doctor import Check

    from .folder import MANIFEST
    from .mvclip import default_model_folder

    folder = default_model_folder()
    if (folder / MANIFEST).is_file():
        return [Check("weights: mvclip (ONNX CLIP)", True, f"{folder}")]
    return [Check("weights: mvclip (ONNX CLIP)", False, f"no exported CLIP at {folder} (MORPH_CACHE_DIR)",
                  "morph metric export-clip openai/clip-vit-base-patch32 (with network access once), "
                  "or pass metric.model=FOLDER")]
