"""``morph export FOLDER --format fbx``: a run's (or an animation folder's) asset as one FBX file.

The FBX is made from the folder's ``mesh.glb`` by :func:`morph.export.fbx.write_fbx_from_glb`
(Blender's FBX exporter): for a run folder the still asset, for an animation folder
(``morph animate``) the asset with one take named after the motion file, baked at the clip's fps.
A run folder is read as ``morph edit`` reads it (complete, hashes as recorded). The file goes
beside the folder by default (``runs/captain`` -> ``runs/captain.fbx``), so the folder's own files
are unchanged. ``--lod NAME`` exports one of the run's levels of detail (``export.lods``,
``lods/NAME.glb``) instead, to ``runs/captain.NAME.fbx``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..errors import ExportError, RunFolderError

__all__ = ["FbxResult", "export_fbx", "default_fbx_path"]


@dataclass(frozen=True)
class FbxResult:
    """What ``export_fbx`` wrote: the FBX, the GLB it came from, the take (None for a still asset), fps."""

    path: Path
    source: Path
    take: str | None
    fps: float | None


def default_fbx_path(folder: str | Path) -> Path:
    """``runs/captain`` -> ``runs/captain.fbx``: beside the folder, not inside it (the folder's files are its own)."""
    folder = Path(folder)
    return folder.parent / f"{folder.resolve().name}.fbx"


def _animation_take(folder: Path) -> tuple[str, float]:
    """The take name (the motion file's stem) and the clip's fps of the animation folder ``folder``."""
    from ..animation.animate import ANIMATION_MARKER, load_clip

    try:
        document = json.loads((folder / ANIMATION_MARKER).read_text(encoding="utf-8"))
        take = Path(str(document["motion"]["file"])).stem
    except (OSError, ValueError, KeyError, TypeError):
        take = folder.name
    clip_path = folder / "clip.npz"
    if not clip_path.is_file():
        raise RunFolderError(f"animation folder {folder} has no clip.npz; re-create it with `morph animate`")
    return take or "take", float(load_clip(clip_path).fps)


def _source(folder: Path) -> tuple[Path, str | None, float | None]:
    """The folder's GLB, take and fps; a folder that is neither a finished run nor an animation folder is refused."""
    from ..animation.animate import is_animation_folder
    from .folder import load_run

    if is_animation_folder(folder):
        take, fps = _animation_take(folder)
    else:
        load_run(folder)  # complete, hashes as recorded; says what to do otherwise
        take, fps = None, None
    glb = folder / "mesh.glb"
    if not glb.is_file():
        raise RunFolderError(f"{folder} has no mesh.glb, which the FBX is made from; re-create the folder "
                             f"(`morph run`, `morph edit` or `morph animate`)")
    return glb, take, fps


def _lod_source(folder: Path, lod: str) -> Path:
    """The GLB of level of detail ``lod`` of run folder ``folder`` (``export.lods``: ``lods/<name>.glb``)."""
    from ..animation.animate import is_animation_folder
    from .folder import load_run

    if is_animation_folder(folder):
        raise RunFolderError(f"--lod {lod}: animation folder {folder} holds no levels of detail (morph animate moves "
                             f"the main mesh); export its run folder's LOD instead")
    record = load_run(folder)
    names = [str(entry.get("name")) for entry in (record.manifest or {}).get("lods", []) or []]
    if lod not in names:
        offered = ", ".join(names) or "none (the run set no export.lods)"
        raise RunFolderError(f"--lod {lod}: run {folder} has no such level of detail; its LODs: {offered}")
    return folder / "lods" / f"{lod}.glb"


def export_fbx(folder: str | Path, output: str | Path | None = None, overwrite: bool = False,
               lod: str | None = None) -> FbxResult:
    """Write the FBX of run or animation folder ``folder`` to ``output`` (default ``FOLDER.fbx`` beside it).

    ``lod``: a level of detail of the run (a name of its ``export.lods``) instead of the main mesh, from
    ``lods/<lod>.glb``, by default to ``FOLDER.<lod>.fbx`` beside the folder (Unreal and Unity import a
    LOD per file). An existing ``output`` is an ``OutputExistsError`` unless ``overwrite`` (the overwrite
    rule of :func:`morph.owned_folder.claim_file`); the suffix must be ``.fbx``.
    """
    from ..export.blender import find_blender
    from ..export.fbx import write_fbx_from_glb
    from ..owned_folder import claim_file

    folder = Path(folder)
    if output is None:
        output = default_fbx_path(folder)
        output = output.with_name(f"{output.stem}.{lod}.fbx") if lod else output
    output = Path(output)
    if output.suffix.lower() != ".fbx":
        raise ExportError(f"{output}: an FBX file ends in .fbx; give e.g. -o {output.with_suffix('.fbx')}")
    # claimed before any work (one writer; a file that appears meanwhile is kept: morph.owned_folder)
    with claim_file(output, "morph export", overwrite, noun="FBX", example="asset.fbx") as path:
        find_blender("FBX export")  # a missing Blender is said before the folder is read
        glb, take, fps = (_lod_source(folder, lod), None, None) if lod else _source(folder)
        write_fbx_from_glb(glb, path, fps=fps, take=take)
    return FbxResult(output, glb, take, fps)
