"""Loading the built body prior needs no anny (a machine that only runs, e.g. the GPU-check kit's)."""

from __future__ import annotations

import importlib.metadata

import pytest

from morph_body.prior import BodyConfig, cached_prior_path


def test_the_cached_prior_is_found_by_the_pinned_anny_version_when_anny_is_absent(monkeypatch) -> None:
    pytest.importorskip("anny")
    with_anny = cached_prior_path(BodyConfig())
    version = importlib.metadata.version

    def without_anny(name: str) -> str:
        if name == "anny":
            raise importlib.metadata.PackageNotFoundError(name)
        return version(name)

    monkeypatch.setattr(importlib.metadata, "version", without_anny)
    # morph-body pins anny==X: the same key, so the same cached file
    assert cached_prior_path(BodyConfig()) == with_anny
