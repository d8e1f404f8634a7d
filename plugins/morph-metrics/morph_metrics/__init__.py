"""morph-metrics: the ``mvclip`` metric (multi-view CLIP score, thesis §5.2) on onnxruntime.

Scoring needs onnxruntime, tokenizers, pillow and numpy — not torch. Exporting a Hugging Face
CLIP model to the folder it reads (``morph metric export-clip``, :func:`export_clip`) needs the
``export`` extra (torch, transformers, onnx, onnxscript). Names are imported lazily.
"""

from __future__ import annotations

from morph.lazy import attach

_EXPORTS = {
    "MVCLIPMetric": "morph_metrics.mvclip",
    "default_model_folder": "morph_metrics.mvclip",
    "mv_clip": "morph_metrics.formula",
    "read_clip_folder": "morph_metrics.folder",
    "ClipFolder": "morph_metrics.folder",
    "export_clip": "morph_metrics.export",
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
