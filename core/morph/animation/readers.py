"""Which reader turns a motion file into a :class:`~morph.animation.clip.Clip`, by its format.

Every reader has the signature ``read(path: Path, target: AnimationTarget, **options) -> Clip``
and raises a :class:`morph.errors.MorphError` subclass naming the file and the fix for input it
cannot use. Options every skeletal reader takes: ``fps`` (resample to it; default the file's,
24 for the walk cycle, 30 for FK poses; glTF stores no rate: the rate of its keys where they are
evenly spaced, else 30); per format: ``scale``/``up`` (BVH), ``cycles`` (walk cycle), ``frames``
(FK pose), ``animation`` (glTF). Readers are imported only
when their format is used.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Callable

from .clip import AnimationTarget, Clip

__all__ = ["READERS", "motion_format", "read_motion"]

#: format -> "module:function" (relative to ``morph.animation``).
READERS: dict[str, str] = {
    "bvh": ".bvh:read_bvh",                   # BVH motion capture (any skeleton)
    "mpfb_walk": ".mpfb:read_walk_cycle",     # MPFB2 walk-cycle JSON (Bézier F-curves + IK)
    "mpfb_pose": ".mpfb:read_fk_pose",        # anny's MPFB2 FK pose files (poses/<rig>_fk/*.json)
    "gltf": ".gltf_motion:read_gltf_motion",  # the animation of a glTF/GLB file
    "livelink": ".livelink:read_livelink_csv",  # Live Link Face CSV (ARKit blend-shape capture)
}


def motion_format(path: Path) -> str:
    """The format key of ``path`` (by suffix; a JSON file by its top-level keys)."""
    from ..errors import InputFileError

    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return "bvh"
    if suffix in (".glb", ".gltf"):
        return "gltf"
    if suffix == ".csv":
        return "livelink"
    if suffix == ".json":
        try:
            data = json.loads(path.read_text(encoding="utf-8-sig"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise InputFileError(f"{path}: not a readable JSON motion file ({error}); give an MPFB2 walk cycle "
                                 f"or an anny FK pose file") from None
        if isinstance(data, dict) and "animation_data" in data:
            return "mpfb_walk"
        if isinstance(data, dict):
            return "mpfb_pose"
        kind = {list: "a list", str: "a string", bool: "true/false", type(None): "null"}.get(type(data), "a number")
        raise InputFileError(f"{path}: this JSON file holds {kind} at its top level, but a motion .json is one "
                             f"object: an MPFB2 walk cycle ({{\"animation_data\": …}}) or an anny FK pose "
                             f"({{\"bone name\": rotation, …}}); give such a file, or a .bvh, .glb/.gltf or "
                             f"Live Link Face .csv")
    raise InputFileError(f"{path}: unknown motion format {suffix!r}; morph reads .bvh, .glb/.gltf, "
                         f"Live Link Face .csv, MPFB2 walk-cycle and FK-pose .json")


def read_motion(path: Path, target: AnimationTarget, **options) -> Clip:
    """Read ``path`` into a clip retargeted onto ``target`` (``options``: the module docstring)."""
    module_name, function_name = READERS[motion_format(path)].split(":")
    reader: Callable[..., Clip] = getattr(importlib.import_module(module_name, __package__), function_name)
    return reader(path, target, **options)
