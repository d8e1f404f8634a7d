"""morph-metrics: the ``mvclip`` metric (multi-view CLIP score, thesis §5.2) on onnxruntime.

Scoring needs onnxruntime, tokenizers, pillow and numpy — not torch. Exporting a Hugging Face
CLIP model to the folder it reads (``morph metric export-clip``, :func:`export_clip`) needs the
``export`` extra (torch, transformers, onnx, onnxscript). Names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "MVCLIPMetric": "morph_metrics.mvclip",
    "default_model_folder": "morph_metrics.mvclip",
    "mv_clip": "morph_metrics.formula",
    "read_clip_folder": "morph_metrics.folder",
    "ClipFolder": "morph_metrics.folder",
    "export_clip": "morph_metrics.export",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'morph_metrics' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
