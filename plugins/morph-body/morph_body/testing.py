"""What tests of the body prior share (its own, and any that build it): the quick build's settings.

``SMALL``: a prior built from 16 sampled shapes with 8 components instead of the default 500 and
100 — the same topology, rig and expressions, built in seconds, for tests that need a build but
not the full shape space.
"""

from __future__ import annotations

__all__ = ["SMALL", "require_makehuman_assets"]

SMALL = {"num_shapes": 16, "num_components": 8}  # BodyPrior.Config fields


def require_makehuman_assets() -> None:
    """Skip the calling test, saying where the files come from, unless ``$MORPH_MAKEHUMAN_ASSETS`` is set
    (CI unpacks ``../shared/data/makehuman-assets`` there; a user runs ``morph assets fetch makehuman``)."""
    import os

    import pytest

    if not os.environ.get("MORPH_MAKEHUMAN_ASSETS"):
        pytest.skip("MakeHuman's assets are not here: set $MORPH_MAKEHUMAN_ASSETS to the unpacked folder "
                    "(../shared/data/makehuman-assets, or `morph assets fetch makehuman --dest DIR`)")
