"""An FBX for Unity and Unreal from a GLB, written by Blender's own FBX exporter.

The script that runs inside Blender is :mod:`morph.export.fbx_blender` (its docstring gives every
setting and why): the GLB's mesh with its UVs, the skeleton bone for bone with its skin weights,
every shape key, the textures embedded in the file and, given ``fps``, one take baked at the
clip's frames. Units are centimetres with no node scale (``UnitScaleFactor = 1``) and axes y-up,
-z forward, which Unreal (centimetres) and Unity (its "Convert Units" makes metres) import at true
size without a manual fix. Blender is found as :func:`morph.export.blender.find_blender` says
(``MORPH_BLENDER``, ``blender`` on PATH, or the ``bpy`` module); ``morph doctor`` reports which.
:func:`morph.run.fbx.export_fbx` does it for a run or animation folder (``morph export``).
"""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ExportError

__all__ = ["write_fbx_from_glb"]


def write_fbx_from_glb(glb: str | Path, output: str | Path, fps: float | None = None, take: str | None = None,
                       timeout: float = 900.0) -> Path:
    """Blender turns ``glb`` into the FBX ``output`` (written atomically; no existence check here)."""
    from ..atomic import atomic_path
    from .blender import find_blender, run_blender_script

    blender = find_blender("FBX export")  # before any temporary file
    script = Path(__file__).with_name("fbx_blender.py")
    output = Path(output)
    with atomic_path(output, suffix=".fbx") as tmp:
        arguments = json.dumps({"glb": str(Path(glb).resolve()), "fbx": str(tmp.resolve()), "fps": fps, "take": take})
        run_blender_script(script, arguments, what=f"FBX export of {glb}", timeout=timeout, blender=blender)
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise ExportError(f"FBX export of {glb}: Blender finished without writing {output}; run "
                              f"`morph doctor` to check the Blender it found")
    return output
