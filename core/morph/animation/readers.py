"""Which reader turns a motion file into a :class:`~morph.animation.clip.Clip`, by its format.

The file is read once, by :func:`morph.io.motion.read_motion_file`, which sniffs its format (a
``.json`` by its top-level keys) and parses it; the reader of that format takes the resulting
:class:`~morph.io.motion.MotionFile` (its content, never the file again).

Every reader has the signature ``read(source: Path | MotionFile, target: AnimationTarget, **options) -> Clip``
and raises a :class:`morph.errors.MorphError` subclass naming the file and the fix for input it
cannot use. Options every skeletal reader takes: ``fps`` (resample to it; default the file's,
24 for the walk cycle, 30 for FK poses; glTF stores no rate: the rate of its keys where they are
evenly spaced, else 30); per format: ``scale``/``up`` (BVH), ``cycles`` (walk cycle), ``frames``
(FK pose), ``animation`` (glTF). Readers are imported only
when their format is used.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Callable

from ..io.motion import MotionFile, read_motion_file
from .clip import AnimationTarget, Clip

__all__ = ["READERS", "read_motion"]

#: format (a key of :data:`morph.io.motion.MOTION_FORMATS`) -> "module:function" (relative to ``morph.animation``).
READERS: dict[str, str] = {
    "bvh": ".bvh:read_bvh",                   # BVH motion capture (any skeleton)
    "mpfb_walk": ".mpfb:read_walk_cycle",     # MPFB2 walk-cycle JSON (Bézier F-curves + IK)
    "mpfb_pose": ".mpfb:read_fk_pose",        # anny's MPFB2 FK pose files (poses/<rig>_fk/*.json)
    "gltf": ".gltf_motion:read_gltf_motion",  # the animation of a glTF/GLB file
    "livelink": ".livelink:read_livelink_csv",  # Live Link Face CSV (ARKit blend-shape capture)
}


def read_motion(source: str | Path | MotionFile, target: AnimationTarget, **options) -> Clip:
    """Read ``source`` (a path, or the :class:`~morph.io.motion.MotionFile` read from it) into a clip
    retargeted onto ``target`` (``options``: the module docstring)."""
    motion = source if isinstance(source, MotionFile) else read_motion_file(source)
    module_name, function_name = READERS[motion.format].split(":")
    reader: Callable[..., Clip] = getattr(importlib.import_module(module_name, __package__), function_name)
    return reader(motion, target, **options)
