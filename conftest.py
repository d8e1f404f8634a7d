"""Suite-wide settings: tests never reach the Hugging Face Hub."""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
# Tiny models on a 2-core machine: one intra-op thread avoids thread contention (measured ~4x
# faster); MORPH_TEST_THREADS raises it. Subprocesses inherit OMP_NUM_THREADS.
os.environ.setdefault("OMP_NUM_THREADS", os.environ.get("MORPH_TEST_THREADS", "1"))

import torch  # noqa: E402  (after the environment is set)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))



import pytest  # noqa: E402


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
    import shutil

    path = shutil.which("blender")
    if path is None:
        message = "Blender is not installed (Debian: apt-get install blender)"
        if os.environ.get("MORPH_REQUIRE_BLENDER") == "1":  # CI installs it: a missing Blender is a failure there
            pytest.fail(message)
        pytest.skip(message)
    return path
