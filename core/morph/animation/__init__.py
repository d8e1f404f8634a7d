"""Motion on finished assets: clips, readers of motion files, retargeting, animated export.

The names skeletons and face rigs go by (the humanoid bones, ARKit's blend shapes) are
:mod:`morph.rigs`', shared with the exporters.
"""

from .clip import AnimationTarget, Clip
from .readers import read_motion
from .retarget import SourceMotion, retarget
from .target import animation_target

__all__ = ["AnimationTarget", "Clip", "animation_target", "read_motion", "SourceMotion", "retarget"]
