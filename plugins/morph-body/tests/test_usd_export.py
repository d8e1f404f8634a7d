"""The body run folder's USD: Pixar's validators pass, and UsdSkel skins it as the GLB does, at rest and posed."""

from __future__ import annotations

import pytest
import torch

from morph.testing.usd import check_run_usd, write_prior_run

pytestmark = pytest.mark.slow  # the session's first use builds the body prior


def test_body_usd_passes_the_validators_and_skins_like_the_glb(tmp_path, body_prior):
    coefficients = torch.zeros(body_prior.num_coefficients)
    coefficients[:2] = torch.tensor([1.0, -0.5]) * body_prior.bounds[1][:2]
    folder = write_prior_run(tmp_path / "body", body_prior, "body", coefficients, shape_keys=2)
    verts = body_prior.vertices(coefficients[None])[0].numpy()
    usd = check_run_usd(folder, body_prior, verts, shape_keys=2)
    assert len(usd.joints) == len(body_prior.topology.joint_names) > 50


@pytest.mark.parametrize("rig, joint", [("mixamo", "mixamorig:LeftUpLeg"), ("game_engine", "thigh_l")])
def test_each_rig_exports_its_own_joint_names(tmp_path, rig_prior, rig, joint):
    """USD joint paths are sanitised (``mixamorig:Hips`` is no identifier) but ``jointNames`` keep
    the rig's names, as the GLB's joint nodes do, so a retargeter maps by name."""
    from morph.testing.validators import assert_valid_gltf

    prior = rig_prior(rig)
    coefficients = 0.5 * prior.bounds[1]
    folder = write_prior_run(tmp_path / rig, prior, "body", coefficients)
    usd = check_run_usd(folder, prior, prior.vertices(coefficients[None])[0].numpy())
    assert joint in usd.joint_names and usd.joint_names == list(prior.topology.joint_names)
    assert all(":" not in element for path in usd.joints for element in path.split("/"))
    assert_valid_gltf(folder / "mesh.glb")
