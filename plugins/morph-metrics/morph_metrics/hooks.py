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
                           f"(pip install -e 'plugins/morph-metrics[export]')"}
    from .tiny import FOLDER_NAME, write_random_clip

    write_random_clip(Path(folder) / FOLDER_NAME, seed)
    return {"path": FOLDER_NAME,
            "what": "mvclip: a tiny CLIP with RANDOM weights, for trying `morph score` (its scores mean nothing)",
            "use": "morph score RUN_OR_MESH -p PROMPT --model {path}"}


CLIP_REPO = "openai/clip-vit-base-patch32"
#: what export-clip reads from the Hub repository (transformers' from_pretrained of CLIPModel + tokenizer)
CLIP_FILES = ("config.json", "model.safetensors", "preprocessor_config.json", "tokenizer.json", "tokenizer_config.json",
              "vocab.json", "merges.txt", "special_tokens_map.json")


@hookimpl
def morph_weight_sources(config) -> list:
    """mvclip's exported ONNX CLIP (``morph weights list|fetch mvclip``): made from openai/clip-vit-base-patch32."""
    from pathlib import Path

    from morph.weight_sources import DefaultSource, SourceStatus

    from .folder import MANIFEST
    from .mvclip import default_model_folder

    if config is not None and "metric" in config and str(config.metric.get("name", "mvclip")) != "mvclip":
        return []
    configured = str(config.metric.model) if config is not None and "metric" in config else ""
    folder = Path(configured).expanduser() if configured else default_model_folder()

    def status() -> SourceStatus:
        if (folder / MANIFEST).is_file():
            return SourceStatus(True, f"exported CLIP at {folder}")
        return SourceStatus(False, f"no exported CLIP at {folder} ({MANIFEST} missing)")

    return [DefaultSource(
        plugin="mvclip", part="CLIP (ONNX)", model="OpenAI CLIP ViT-B/32, both towers exported to ONNX",
        sources=(CLIP_REPO,), files=CLIP_FILES, size="605 MB download, ≈600 MB exported", licence="MIT (OpenAI CLIP)",
        looks_first=f"metric.model, else {default_model_folder()} (MORPH_CACHE_DIR)",
        instead="metric.model=FOLDER (a folder written by morph metric export-clip)", status=status,
        fetch=lambda: _fetch_clip(folder),
        note="fetch downloads the Hub files, then runs morph metric export-clip")]


def _fetch_clip(folder) -> list:
    """Download openai/clip-vit-base-patch32 into the Hugging Face cache and export it to ``folder``."""
    from pathlib import Path

    from huggingface_hub import constants, snapshot_download

    from morph.errors import WeightsNotFoundError
    from morph.weight_sources import Fetched

    from .folder import MANIFEST

    if (folder / MANIFEST).is_file():
        return [Fetched(folder, sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()),
                        f"{folder} (already exported)")]
    if constants.HF_HUB_OFFLINE:
        raise WeightsNotFoundError(
            f"cannot download the mvclip CLIP while HF_HUB_OFFLINE=1: {', '.join(CLIP_FILES)} (605 MB) from "
            f"https://huggingface.co/{CLIP_REPO} into {constants.HF_HUB_CACHE}, exported to {folder}; unset "
            f"HF_HUB_OFFLINE and run `morph weights fetch mvclip` with network access, or pass metric.model=FOLDER")
    snapshot = Path(snapshot_download(CLIP_REPO, allow_patterns=list(CLIP_FILES)))
    fetched = [Fetched(snapshot, sum(p.stat().st_size for p in snapshot.iterdir() if p.is_file()), CLIP_REPO)]
    try:
        from .export import export_clip
    except ImportError as exc:
        from morph.errors import PluginImportError

        raise PluginImportError(f"downloaded {CLIP_REPO} to {snapshot}; exporting it to ONNX needs the export extra: "
                                f"`pip install -e 'plugins/morph-metrics[export]'`, then `morph weights fetch mvclip` "
                                f"again ({exc})") from exc
    export_clip(CLIP_REPO, folder)  # from the cache just filled; the manifest records the Hub id
    return fetched + [Fetched(folder, sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()),
                              f"ONNX export of {CLIP_REPO}")]
