"""Motion on finished assets: clips, readers of motion files, retargeting, animated export."""

from .clip import AnimationTarget, Clip
from .readers import read_motion
from .target import animation_target

__all__ = ["AnimationTarget", "Clip", "animation_target", "read_motion"]
