"""Fixtures of the animation tests: the tiny prior, and small body builds per rig (built once per session).

``body_prior(rig)`` builds the body prior from 16 sampled shapes and 8 components on ``rig``.
Today's body prior has one rig (anny's own, ``anny``); the other rigs need the ``geometry.rig``
option, and their cases skip, saying so, until the body prior has it.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

#: the rigs every animated output is checked on
RIGS = ("anny", "game_engine", "mixamo", "cmu_mb", "default")
SMALL_BODY = {"num_shapes": 16, "num_components": 8}


@pytest.fixture(scope="session")
def animation_cache_dir(tmp_path_factory) -> Path:
    existing = os.environ.get("MORPH_CACHE_DIR")
    return Path(existing) if existing else tmp_path_factory.mktemp("morph-cache")


@pytest.fixture(scope="session")
def body_priors(animation_cache_dir):
    """rig -> small body prior, built on first use."""
    built = {}

    def get(rig: str):
        try:
            from morph_body.prior import BodyPrior
        except ImportError as exc:
            pytest.skip(f"body prior unavailable: {exc}")
        fields = {f.name for f in dataclasses.fields(BodyPrior.Config)}
        settings = dict(SMALL_BODY)
        if "rig" in fields:
            settings["rig"] = rig
        elif rig != "anny":
            pytest.skip(f"the body prior has no geometry.rig option yet; only its anny rig can be checked, not {rig!r}")
        if rig not in built:
            with pytest.MonkeyPatch.context() as patch:
                patch.setenv("MORPH_CACHE_DIR", str(animation_cache_dir))
                built[rig] = (BodyPrior(BodyPrior.Config(**settings)), settings)
        return built[rig]
    return get
