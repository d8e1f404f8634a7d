"""The real validators as test assertions: the Khronos glTF validator, with one rule for when it is absent.

    from morph.testing.validators import assert_valid_gltf

    assert_valid_gltf(folder / "mesh.glb")              # part of a larger test: checked when it can run
    assert_valid_gltf(folder / "mesh.glb", skip=True)   # the test's whole point: skipped when it cannot

The validator is Node.js plus the ``gltf-validator`` npm package (``MORPH_GLTF_VALIDATOR`` names
its folder; :mod:`morph.export.validate`). Without it the check is skipped, or the test is (``skip``),
unless ``MORPH_REQUIRE_GLTF_VALIDATOR=1`` (CI sets it): then a missing package fails the test with
the install hint, so CI cannot pass without having validated.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ..export import error_messages, validate_gltf, validator_unavailable_reason

__all__ = ["assert_valid_gltf"]


def assert_valid_gltf(path: str | Path, *, skip: bool = False) -> dict | None:
    """The validator's report for ``path`` after asserting it has no error; None when the validator
    cannot run here (``skip``: the calling test is skipped instead, with the reason)."""
    reason = validator_unavailable_reason()
    if reason is not None:
        if skip:
            pytest.skip(reason)
        return None
    report = validate_gltf(path)
    assert report["issues"]["numErrors"] == 0, f"{path}: " + "; ".join(error_messages(report))
    return report
