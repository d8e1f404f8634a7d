"""Fixtures of the batch tests: real runs of the real engine at tiny settings.

Rows run the installed ``example`` geometry plugin (a capsule, here 20 vertices) with the
``torch`` renderer and the tiny SD1.5 of ``morph dev tiny-models``, 2 iterations at 16–32 px —
about 0.5 s a row once the plugins are loaded. Processes that must die mid-row load a
``morph.hooks`` plugin from a folder of installed-distribution metadata put on their
``PYTHONPATH`` (the registry's ordinary entry points; Ray workers get it through
``runtime_env``); it SIGKILLs its own process at step 1 of a run, once, when a marker file
exists — whoever deletes the marker first dies.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from .helpers import KILL_HOOK, TINY_OVERRIDES


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory):
    from morph_diffusion.tiny import write_tiny_models

    return write_tiny_models(tmp_path_factory.mktemp("batch-diffusion") / "tiny")


@pytest.fixture(scope="session")
def tiny_overrides(tiny_models) -> list[str]:
    return TINY_OVERRIDES + [f"diffusion.model={tiny_models.sd15}"]


@pytest.fixture(scope="session")
def tiny_resolve(tiny_overrides):
    from morph.run import resolve_config

    def resolve(dotlist: list[str], values: dict | None = None):
        return resolve_config(None, tiny_overrides + list(dotlist), values=values)
    return resolve


@pytest.fixture(scope="session")
def kill_hook_site(tmp_path_factory) -> Path:
    """A folder holding the kill hook as an installed distribution (``morph.hooks`` entry point)."""
    site = tmp_path_factory.mktemp("kill-hook-site")
    dist_info = site / "morph_batch_test_kill-0.1.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text("Metadata-Version: 2.1\nName: morph-batch-test-kill\nVersion: 0.1\n")
    (dist_info / "entry_points.txt").write_text("[morph.hooks]\nbatch_test_kill = morph_batch_test_kill\n")
    (site / "morph_batch_test_kill.py").write_text(KILL_HOOK)
    return site


@pytest.fixture(scope="session")
def tiny_clip(tmp_path_factory) -> Path:
    """A tiny random CLIP exported by the real ``morph metric export-clip`` (the mvclip model folder)."""
    from typer.testing import CliRunner

    from morph_cli.app import app
    from morph_metrics.tiny import build_random_clip

    root = tmp_path_factory.mktemp("batch-clip")
    source = build_random_clip(root / "hf", seed=0)
    result = CliRunner().invoke(app, ["metric", "export-clip", str(source), str(root / "onnx")])
    assert result.exit_code == 0, result.output
    return root / "onnx"
