"""Fixtures: a tiny random CLIP saved in Hugging Face format, exported by the real `morph metric export-clip`."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from morph_cli.testing import run_cli
from morph_metrics.tiny import build_random_clip


@pytest.fixture(scope="session")
def tiny_clip_source(tmp_path_factory) -> Path:
    return build_random_clip(tmp_path_factory.mktemp("tiny-clip") / "hf", seed=0)


@pytest.fixture(scope="session")
def exported_clip(tiny_clip_source, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny-clip-onnx") / "export"
    result = run_cli("metric", "export-clip", str(tiny_clip_source), str(out))
    assert result.exit_code == 0, (result.output, result.exception)
    return out


@pytest.fixture
def exported_copy(exported_clip, tmp_path) -> Path:
    """A private copy of the export that a test may damage."""
    return Path(shutil.copytree(exported_clip, tmp_path / "copy"))
