"""Fixtures for engine tests: the tiny rigged prior and the weight-free diffusion prior, registered.

``tiny_config(folder, *overrides)`` resolves a config for a run of a few steps at a few pixels
(the engine's defaults stay the thesis recipe; tests only shrink sizes and counts).
``morph_cache`` is the morph cache of the session (``$MORPH_CACHE_DIR`` when set, as in CI, so a
body prior is built once per CI run); ``SMALL_BODY`` selects a quick body build from 16 shapes.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from morph.testing.tiny_prior import TINY_RUN  # noqa: F401  (the suite imports it from here too)

#: the body prior built from a few sampled shapes (same topology and rig as the default build)
SMALL_BODY = ("geometry.name=body", "geometry.num_shapes=16", "geometry.num_components=8")


@pytest.fixture(autouse=True)
def _with_tiny_plugins(tiny_plugins):  # every test here runs the tiny plugins (morph's pytest plugin)
    yield


@pytest.fixture
def tiny_config():
    from morph.run import resolve_config

    def make(folder, *overrides: str):
        return resolve_config(overrides=[*TINY_RUN, f"run.output={folder}", *overrides])
    return make


@pytest.fixture(scope="session")
def morph_cache(tmp_path_factory) -> Path:
    existing = os.environ.get("MORPH_CACHE_DIR")
    return Path(existing) if existing else tmp_path_factory.mktemp("morph-cache")


@pytest.fixture
def body_available(monkeypatch, morph_cache):
    """Point the morph cache at the session's and skip when the body plugin cannot load."""
    monkeypatch.setenv("MORPH_CACHE_DIR", str(morph_cache))
    try:
        from morph.registry import get_plugin_class

        get_plugin_class("geometry", "body")
    except Exception as exc:  # the plugin is built by others; skip with its error until it loads
        pytest.skip(f"body prior unavailable: {exc}")
