"""``morph vrm`` on a body run: every humanoid bone of the prior's map on its joint node, VRM's required
bones present, the ARKit presets bound, MakeHuman's CC0 named in the meta.
(three-vrm's loading of a VRM is checked in tests/export/test_vrm.py.)"""

from __future__ import annotations

import pygltflib as gl
import torch

from morph.export.vrm import VRM_REQUIRED_BONES


def test_a_body_run_exports_as_a_vrm_avatar(small_body_prior, tmp_path):
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import write_run_outputs
    from morph.run.vrm import export_run_vrm
    from morph.testing.tiny_prior import tiny_textures

    prior = small_body_prior
    humanoid = dict(getattr(prior, "humanoid_bones", None) or {})
    assert humanoid, "the body prior lost its humanoid bone map (humanoid_bones): the sampler writes one"
    coefficients = torch.zeros(prior.num_coefficients)
    config = OmegaConf.create({"geometry": {"name": "body", "num_shapes": prior.config.num_shapes,
                                            "num_components": prior.config.num_components},
                               "run": {"prompt": "an old sea captain"}})
    folder = write_run_outputs(tmp_path / "run", prior, coefficients, box_inverse(coefficients, *prior.bounds),
                               tiny_textures(prior.topology, size=16), None, config, None, prior_name="body")
    path = export_run_vrm(folder, tmp_path / "captain.vrm")
    gltf = gl.GLTF2.load_binary(str(path))
    vrm = gltf.extensions["VRMC_vrm"]
    bones = {bone: gltf.nodes[entry["node"]].name for bone, entry in vrm["humanoid"]["humanBones"].items()}
    assert bones == humanoid and set(VRM_REQUIRED_BONES) <= set(bones)
    targets = gltf.meshes[0].extras["targetNames"]
    presets = vrm["expressions"]["preset"]
    assert [(targets[b["index"]], b["weight"]) for b in presets["aa"]["morphTargetBinds"]] == [("jawOpen", 0.9)]
    assert len(presets["angry"]["morphTargetBinds"]) == 8  # the body has every ARKit shape: full mixes
    assert vrm["meta"]["name"] == "an old sea captain" and "MakeHuman" in vrm["meta"]["thirdPartyLicenses"]
    assert "CC0 1.0" in vrm["meta"]["thirdPartyLicenses"]
