"""The validator wrapper: it finds the npm package, reports real errors, and says how to install it."""

from __future__ import annotations

import pygltflib
import pytest
import torch

from morph.errors import MorphError
from morph.export import error_messages, validate_gltf, validator_unavailable_reason, write_glb
from morph.export.validate import find_validator
from morph.testing.tiny_prior import TinyPrior


def test_a_broken_file_is_reported_with_errors(tmp_path):
    reason = validator_unavailable_reason()
    if reason:
        pytest.skip(reason)
    prior = TinyPrior()
    path = tmp_path / "mesh.glb"
    write_glb(path, prior.vertices(torch.zeros(1, 4))[0], prior.topology)
    gltf = pygltflib.GLTF2.load_binary(str(path))
    position = gltf.accessors[gltf.meshes[0].primitives[0].attributes.POSITION]
    position.max = [value + 1.0 for value in position.max]  # bounds no longer match the data
    gltf.save_binary(str(tmp_path / "broken.glb"))
    report = validate_gltf(tmp_path / "broken.glb")
    assert report["issues"]["numErrors"] >= 1
    assert any("ACCESSOR_MAX_MISMATCH" in message for message in error_messages(report))


def test_missing_validator_gives_the_install_hint(tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_GLTF_VALIDATOR", str(tmp_path))
    with pytest.raises(MorphError, match="npm install gltf-validator"):
        find_validator()
    with pytest.raises(MorphError, match="npm install gltf-validator"):
        validator_unavailable_reason(required=True)


def test_validating_a_missing_file_names_it(tmp_path):
    with pytest.raises(MorphError, match="nope.glb does not exist"):
        validate_gltf(tmp_path / "nope.glb")
