"""The converted model, cached as a morph prior file so that later loads take milliseconds.

File: ``<morph cache>/priors/ictface-<key>.safetensors`` (``morph.paths.cache_dir("priors")``,
so ``$MORPH_CACHE_DIR`` moves it). The key hashes the converter version, the resolved source
folder, the name, size and modification time of every file read, and ``num_identities``: editing,
replacing or adding a file, or asking for another identity count, converts again. The cache
holds the full mesh; the submesh selection is cut from it on load (milliseconds), so switching
``geometry.submeshes`` never re-reads the OBJ files. A damaged cache file is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from morph.errors import PriorFileError
from morph.paths import cache_dir
from morph.prior import LinearModel, load_prior, save_prior

from .convert import convert_facekit
from .source import expression_shapes, read_vertex_indices, source_files

__all__ = ["CONVERTER_VERSION", "cached_prior_path", "load_or_convert"]

CONVERTER_VERSION = 2  # 2: the published shapes vertex_indices.json does not list are read too


def cached_prior_path(folder: Path, num_identities: int) -> Path:
    """Where the conversion of ``folder`` with ``num_identities`` is (or will be) cached.

    Raises ``PriorFileError`` when a source file is missing, before anything is converted.
    """
    expression_names = expression_shapes(folder, read_vertex_indices(folder))
    files = source_files(folder, num_identities, expression_names)
    stats = [(path.name, path.stat().st_size, path.stat().st_mtime_ns) for path in files]
    key = json.dumps({"converter": CONVERTER_VERSION, "folder": str(folder),
                      "num_identities": num_identities, "files": stats})
    return cache_dir("priors") / f"ictface-{hashlib.sha256(key.encode()).hexdigest()[:20]}.safetensors"


def load_or_convert(folder: Path, num_identities: int = 100, rebuild: bool = False,
                    progress: bool | None = None) -> tuple[LinearModel, Path]:
    """The full-mesh model of ``folder`` and its cache file; converts on a miss or ``rebuild``."""
    path = cached_prior_path(folder, num_identities)
    if path.is_file() and not rebuild:
        try:
            return load_prior(path), path
        except PriorFileError:
            pass  # truncated or foreign: convert again below and replace it
    model = convert_facekit(folder, num_identities, progress=progress)
    model.metadata["converter_version"] = CONVERTER_VERSION
    save_prior(path, model)
    return model, path
