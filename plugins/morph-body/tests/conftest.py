"""Fixtures for the body prior: built once per session (or once per CI run) in a test cache.

``$MORPH_CACHE_DIR`` is honoured when set (CI sets it, so the run builds the prior once and
every test reuses it); otherwise the session gets its own cache under pytest's tmp, so the
user cache is never touched. anny's own cache (``ANNY_CACHE_DIR``, default ``~/.cache/anny``)
stays where it is: its first fill takes about a minute and ~0.9 GB, later ones a few seconds.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from morph_body.testing import SMALL  # for tests that need a build, not the full prior


@pytest.fixture(scope="session")
def body_cache_dir(tmp_path_factory) -> Path:
    existing = os.environ.get("MORPH_CACHE_DIR")
    return Path(existing) if existing else tmp_path_factory.mktemp("morph-cache")


@pytest.fixture(autouse=True)
def _morph_cache(monkeypatch, body_cache_dir):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(body_cache_dir))


def _prior(cache: Path, **config):
    from morph_body.prior import BodyPrior

    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MORPH_CACHE_DIR", str(cache))
        return BodyPrior(BodyPrior.Config(**config))


@pytest.fixture(scope="session")
def body_prior(body_cache_dir):
    """The default body prior (500 sampled shapes, K = 100), built on first use."""
    return _prior(body_cache_dir)


@pytest.fixture(scope="session")
def small_body_prior(body_cache_dir):
    """A quick build from a few shapes (same topology and rig as the default)."""
    return _prior(body_cache_dir, **SMALL)


@pytest.fixture(scope="session")
def rig_prior(body_cache_dir):
    """rig name -> a quick build of the body prior on that rig (built once per session)."""
    built: dict = {}

    def get(rig: str):
        if rig not in built:
            built[rig] = _prior(body_cache_dir, rig=rig, **SMALL)
        return built[rig]
    return get
