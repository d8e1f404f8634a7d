"""Fixtures for the benchmark tests: a tiny engine session (the run tests' settings)."""

from __future__ import annotations

import pytest

from morph.registry import register_plugin, unregister_plugin
from morph.testing.fakes import FakeDiffusionPrior
from morph.testing.tiny_prior import TinyPrior

from ..run.conftest import TINY_RUN


@pytest.fixture
def tiny_session(tmp_path):
    """``make(*overrides)``: a session of the tiny prior and the fake diffusion prior, every step textured."""
    from morph.run import resolve_config
    from morph.run.session import build_session

    register_plugin("geometry", TinyPrior)
    register_plugin("diffusion", FakeDiffusionPrior)

    def make(*overrides: str):
        return build_session(resolve_config(overrides=[
            *TINY_RUN, f"run.output={tmp_path / 'run'}", "shading.textureless_probability=0",
            "shading.random_background_probability=0", *overrides]))
    yield make
    unregister_plugin("geometry", TinyPrior.name)
    unregister_plugin("diffusion", FakeDiffusionPrior.name)
