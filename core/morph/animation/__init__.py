"""Motion on finished assets: clips, readers of motion files, retargeting, animated export."""

from .clip import AnimationTarget, Clip
from .humanoid import HUMANOID_BONES, REQUIRED_HUMANOID_BONES, humanoid_map_problems
from .readers import read_motion
from .retarget import SourceMotion, retarget
from .target import animation_target

__all__ = ["AnimationTarget", "Clip", "animation_target", "read_motion", "SourceMotion", "retarget",
           "HUMANOID_BONES", "REQUIRED_HUMANOID_BONES", "humanoid_map_problems"]
