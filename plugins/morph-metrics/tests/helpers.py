"""Helpers of the metric tests: a tiny random-weight CLIP in the real Hugging Face on-disk format
(no Hub access; :mod:`morph_metrics.tiny`, the one ``morph dev tiny-models`` exports), and an
in-process runner of the morph CLI.
"""

from __future__ import annotations

from pathlib import Path

from morph_metrics.tiny import (ANISOTROPY, CONTEXT_LENGTH, IMAGE_MEAN, IMAGE_SIZE, IMAGE_STD,  # noqa: F401
                                LOGIT_SCALE, build_random_clip)


def build_tiny_clip(folder: Path) -> Path:
    return build_random_clip(folder, seed=0)


def run_cli(*args: str):
    """Invoke the morph Typer app in-process; returns typer's Result (exceptions captured, not printed)."""
    from typer.testing import CliRunner

    from morph_cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])
