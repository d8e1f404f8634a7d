"""Motion on finished assets: clips, readers of motion files, retargeting, animated export."""

from .clip import AnimationTarget, Clip

__all__ = ["AnimationTarget", "Clip"]
