"""The ictface run folder's USD: Pixar's validators pass, quads and UDIM tiles kept, 55 ARKit-named blend shapes
plus the shape keys, the same targets as the GLB (which the Khronos validator accepts)."""

from __future__ import annotations

import pytest
import torch

from morph.testing.validators import assert_valid_gltf
from morph.testing.usd import check_run_usd, write_prior_run

pytestmark = pytest.mark.slow  # the real ICT model: conversion on first use, 11k-vertex exports


def test_ictface_usd_passes_the_validators_with_55_blend_shapes_and_shape_keys(tmp_path, face_prior):
    coefficients = torch.zeros(face_prior.num_coefficients)
    coefficients[:3] = torch.tensor([1.5, -2.0, 0.7])
    folder = write_prior_run(tmp_path / "face", face_prior, "ictface", coefficients, shape_keys=3)
    verts = face_prior.vertices(coefficients[None])[0].numpy()
    usd = check_run_usd(folder, face_prior, verts, expression_count=55, shape_keys=3)
    assert len(usd.blend_shapes) == 58 and usd.joints == []  # ICT has no skeleton: blend shapes only
    assert usd.blend_shapes[:3] == ["eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft"]  # ARKit's names
    assert usd.blend_shapes[51:] == ["cheekRaiser_L", "cheekRaiser_R", "PupilDilate_L", "PupilDilate_R",
                                     "pc1", "pc2", "pc3"]
    assert (usd.face_vertex_counts == 4).all()
    report = assert_valid_gltf(folder / "mesh.glb", skip=True)
