"""Where the ICT-FaceKit ``FaceXModel/`` folder is, and which of its files the prior reads.

Lookup order: ``Config.path``, then ``$MORPH_ICT_FACEKIT``, then the folder that
``morph prior fetch ictface`` unpacks into (``<morph cache>/ict-facekit/FaceXModel``). Each may
name the ``FaceXModel`` folder itself or a folder holding it (e.g. a clone of the repository).
Every missing file is reported up front, before any slow parsing, with where to get the model.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from morph.errors import ConfigError, PriorFileError
from morph.paths import cache_dir

__all__ = ["ENV_VAR", "REPOSITORY_URL", "NEUTRAL", "VERTEX_INDICES", "NUM_IDENTITIES",
           "download_hint", "identity_file", "fetch_root", "locate_facekit", "read_vertex_indices",
           "expression_shapes", "source_files"]

ENV_VAR = "MORPH_ICT_FACEKIT"
REPOSITORY_URL = "https://github.com/ICT-VGL/ICT-FaceKit"
NEUTRAL = "generic_neutral_mesh.obj"
VERTEX_INDICES = "vertex_indices.json"
NUM_IDENTITIES = 100  # as published


def download_hint() -> str:
    return (f"ICT Face Model Light is the FaceXModel/ folder of the ICT-FaceKit repository "
            f"({REPOSITORY_URL}, MIT licence, USC Institute for Creative Technologies): run "
            f"`morph prior fetch ictface` to download it into the morph cache (you accept its MIT "
            f"licence), or download/clone the repository and set geometry.path or ${ENV_VAR} to "
            f"its FaceXModel folder")


def identity_file(index: int) -> str:
    return f"identity{index:03d}.obj"


def fetch_root() -> Path:
    """The folder ``fetch`` unpacks ``FaceXModel/`` into by default (not created here: a failed fetch leaves none)."""
    return cache_dir("ict-facekit", create=False)


def _as_model_folder(path: Path) -> Path:
    if not (path / NEUTRAL).is_file() and (path / "FaceXModel" / NEUTRAL).is_file():
        return path / "FaceXModel"
    return path


def locate_facekit(path: str | os.PathLike | None) -> Path:
    """The FaceXModel folder to read; raises ``PriorFileError`` naming what was tried."""
    if path:
        chosen, origin = Path(path).expanduser(), "geometry.path"
    elif os.environ.get(ENV_VAR):
        chosen, origin = Path(os.environ[ENV_VAR]).expanduser(), f"${ENV_VAR}"
    else:
        fetched = fetch_root() / "FaceXModel"
        if not fetched.is_dir():
            raise PriorFileError(f"no ICT-FaceKit model found: geometry.path and ${ENV_VAR} are "
                                 f"unset and {fetched} does not exist. {download_hint()}")
        chosen, origin = fetched, "the fetch cache"
    if not chosen.is_dir():
        raise PriorFileError(f"ICT-FaceKit folder {chosen} (from {origin}) does not exist. "
                             f"{download_hint()}")
    return _as_model_folder(chosen).resolve()


def read_vertex_indices(folder: Path) -> dict:
    """``vertex_indices.json``: expression names, landmarks and vertex sets."""
    path = folder / VERTEX_INDICES
    if not path.is_file():
        raise PriorFileError(f"{path} is missing: it lists the 53 expression shapes and the "
                             f"landmarks, and ships beside the OBJ files. {download_hint()}")
    try:
        indices = json.loads(path.read_text(encoding="utf-8"))
        names = indices["expressions"]
    except (ValueError, KeyError, TypeError) as exc:
        raise PriorFileError(f"{path} is not the ICT-FaceKit vertex index file (needs an "
                             f"'expressions' list; {exc!r}); replace it with the published one. "
                             f"{download_hint()}") from exc
    if not isinstance(names, list) or not all(isinstance(name, str) for name in names):
        raise PriorFileError(f"{path}: 'expressions' must be a list of names. {download_hint()}")
    return indices


def expression_shapes(folder: Path, indices: dict) -> list[str]:
    """The expression shapes to read: the ones ``vertex_indices.json`` lists (all required), then
    the published shapes it does not list (``cheekRaiser_L/R``, ``PupilDilate_L/R``), where present."""
    from morph.rigs.arkit import ICT_ONLY

    listed = list(indices["expressions"])
    return listed + [name for name in ICT_ONLY if name not in listed and (folder / f"{name}.obj").is_file()]


def source_files(folder: Path, num_identities: int, expression_names: list[str]) -> list[Path]:
    """[neutral, vertex_indices.json, identity000 … identity{K-1}, expressions…], all checked.

    ``num_identities`` below 100 is accepted only when asked for: the published model has 100.
    """
    if num_identities < 1:
        raise ConfigError(f"geometry.num_identities={num_identities}; it must be at least 1 "
                          f"(the published model has {NUM_IDENTITIES})")
    names = ([NEUTRAL, VERTEX_INDICES] + [identity_file(k) for k in range(num_identities)]
             + [f"{name}.obj" for name in expression_names])
    missing = [name for name in names if not (folder / name).is_file()]
    if missing:
        shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
        identity_note = ""
        if any(name.startswith("identity") for name in missing):
            identity_note = (f" (geometry.num_identities={num_identities}; set it lower only for a "
                             f"deliberately reduced model)")
        raise PriorFileError(f"ICT-FaceKit folder {folder} is incomplete: missing {shown}"
                             f"{identity_note}. {download_hint()}")
    return [folder / name for name in names]
