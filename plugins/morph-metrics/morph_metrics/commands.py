"""``morph metric export-clip SRC [OUT]``: a Hugging Face CLIP model -> the ONNX folder ``mvclip`` reads.

Registered by :mod:`morph_metrics.hooks`; the command only parses and prints, the work is
:func:`morph_metrics.export.export_clip` (imported when the command runs).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

metric_app = typer.Typer(help="Metric models (MV-CLIP).", no_args_is_help=True)

_INSTALL_HINT = ("export-clip needs the export extra of the MV-CLIP metric plugin: "
                 "`pip install -e 'plugins/morph-metrics[export]'` (torch, transformers>=5, onnx, onnxscript)")


@metric_app.command("export-clip")
def export_clip_command(
    src: str = typer.Argument(..., help="Hub id (e.g. openai/clip-vit-base-patch32; needs network once) "
                                        "or a local folder written by save_pretrained (read offline)."),
    out: Path = typer.Argument(None, help="Output folder (default: <morph cache>/clip/vit-b-32, where "
                                          "the mvclip metric looks)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing output folder."),
    tolerance: float = typer.Option(1e-5, "--tolerance", help="Largest onnxruntime-vs-torch difference accepted."),
    as_json: bool = typer.Option(False, "--json", help="Print the written clip.json."),
) -> None:
    """Export both CLIP towers to ONNX (opset 17), checked against torch before anything is written."""
    from rich.console import Console
    from rich.markup import escape

    from morph.errors import PluginImportError

    try:
        from .export import export_clip
        from .mvclip import default_model_folder
    except ImportError as exc:
        raise PluginImportError(f"{_INSTALL_HINT} ({exc})") from exc

    target = out if out is not None else default_model_folder()
    with Console(stderr=True).status("exporting CLIP") as status:
        manifest = export_clip(src, target, overwrite=overwrite, tolerance=tolerance,
                               progress=lambda message: status.update(escape(message)))
    if as_json:
        typer.echo(json.dumps(manifest, indent=2))
        return
    check = manifest["export_check"]
    Console().print(f"[green]exported[/] {escape(str(manifest['source']))} -> {escape(str(target))}: "
                    f"embed_dim {manifest['embed_dim']}, "
                    f"logit_scale {manifest['logit_scale']:.4g}, onnxruntime vs torch max |Δ| image "
                    f"{check['image_max_abs_difference']:.2g}, text {check['text_max_abs_difference']:.2g}",
                    highlight=False)
