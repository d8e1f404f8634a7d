"""What tests of the body prior share (its own, and any that build it): the quick build's settings.

``SMALL``: a prior built from 16 sampled shapes with 8 components instead of the default 500 and
100 — the same topology, rig and expressions, built in seconds, for tests that need a build but
not the full shape space.
"""

from __future__ import annotations

__all__ = ["SMALL"]

SMALL = {"num_shapes": 16, "num_components": 8}  # BodyPrior.Config fields
