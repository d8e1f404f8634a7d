"""The body run folder's USD: Pixar's validators pass, and UsdSkel skins it as the GLB does, at rest and posed."""

from __future__ import annotations

import pytest
import torch

from tests.export.usd_checks import check_run_usd, write_prior_run

pytestmark = pytest.mark.slow  # the session's first use builds the body prior


def test_body_usd_passes_the_validators_and_skins_like_the_glb(tmp_path, body_prior):
    coefficients = torch.zeros(body_prior.num_coefficients)
    coefficients[:2] = torch.tensor([1.0, -0.5]) * body_prior.bounds[1][:2]
    folder = write_prior_run(tmp_path / "body", body_prior, "body", coefficients, shape_keys=2)
    verts = body_prior.vertices(coefficients[None])[0].numpy()
    usd = check_run_usd(folder, body_prior, verts, shape_keys=2)
    assert len(usd.joints) == len(body_prior.topology.joint_names) > 50
