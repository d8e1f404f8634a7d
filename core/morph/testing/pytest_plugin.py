"""morph's pytest plugin: the fixtures and markers any plugin's tests get by installing morph.

Registered through the ``pytest11`` entry point ``morph`` (the way pytest-django and
pytest-benchmark ship theirs), so a third party's prior, renderer or diffusion plugin needs no
conftest of this repository: ``pip install morph``, then ``pytest`` in the plugin's folder.
``-p no:morph`` turns it off.

Fixtures:

- ``tiny_plugins``: the weight-free test plugins registered under their names for one test,
  geometry ``tiny`` (:class:`~morph.testing.tiny_prior.TinyPrior`) and diffusion ``fake``
  (:class:`~morph.testing.fakes.FakeDiffusionPrior`), so ``geometry.name=tiny diffusion.name=fake``
  runs the real engine in a fraction of a second per step;
- ``blender``: the path of the ``blender`` executable; the test is skipped without one, and fails
  when ``MORPH_REQUIRE_BLENDER=1`` (CI installs Blender, so a missing one is an error there).

Markers: ``slow`` (more than a few seconds) and ``gpu`` (needs CUDA), the two morph's own suite
uses, declared here so ``--strict-markers`` accepts them in a plugin's tests.

Importing this module is cheap (no torch): pytest imports every installed plugin at start-up.
"""

from __future__ import annotations

import os
import shutil

import pytest

__all__ = ["blender", "tiny_plugins"]

MARKERS = ("slow: takes more than a few seconds (still run in CI)",
           "gpu: needs CUDA (skipped when no GPU is present)")


def pytest_configure(config: pytest.Config) -> None:
    for line in MARKERS:
        config.addinivalue_line("markers", line)


@pytest.fixture
def tiny_plugins():
    """The weight-free test plugins registered under their names: geometry ``tiny``, diffusion ``fake``."""
    from morph.registry import register_plugin, unregister_plugin
    from morph.testing.fakes import FakeDiffusionPrior
    from morph.testing.tiny_prior import TinyPrior

    register_plugin("geometry", TinyPrior)
    register_plugin("diffusion", FakeDiffusionPrior)
    yield
    unregister_plugin("geometry", TinyPrior.name)
    unregister_plugin("diffusion", FakeDiffusionPrior.name)


@pytest.fixture(scope="session")
def blender() -> str:
    """Path of Debian's ``blender``; skips without it, fails with ``MORPH_REQUIRE_BLENDER=1`` (as in CI)."""
    path = shutil.which("blender")
    if path is None:
        message = "Blender is not installed (Debian: apt-get install blender)"
        if os.environ.get("MORPH_REQUIRE_BLENDER") == "1":  # CI installs it: a missing Blender is a failure there
            pytest.fail(message)
        pytest.skip(message)
    return path
