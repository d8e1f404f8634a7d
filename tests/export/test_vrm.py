"""VRM 1.0 export (``morph vrm``): the VRMC_vrm extension written, checked by the Khronos validator and
loaded by ``@pixiv/three-vrm`` in headless Chromium (humanoid bones, expression presets that move
the right morph targets, meta with the data's licences).

The asset is a small synthetic humanoid (19 joints, one skinned quad per joint, ARKit-named
expressions on the head). The browser harness (three-vrm's folder, Chromium, the skip rule) is
:mod:`tests.export.three_vrm`.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pygltflib as gl
import pytest
import torch

from morph.errors import MorphError, OutputExistsError
from morph.testing.validators import assert_valid_gltf
from morph.export.vrm import EXPRESSION_PRESETS, VRM_LICENSE_URL, VRM_REQUIRED_BONES
from morph.prior import LinearModel, LinearPrior, topology_from_polygons
from morph.registry import register_plugin, unregister_plugin
from tests.export.three_vrm import IMPORT_MAP, run_page

#: bone -> (parent bone, head position in metres, world: z-up, front -y)
SKELETON = {
    "hips": (None, (0.0, 0.0, 1.0)), "spine": ("hips", (0.0, 0.0, 1.12)), "chest": ("spine", (0.0, 0.0, 1.3)),
    "neck": ("chest", (0.0, 0.0, 1.5)), "head": ("neck", (0.0, 0.0, 1.6)),
    "leftUpperLeg": ("hips", (0.1, 0.0, 0.95)), "leftLowerLeg": ("leftUpperLeg", (0.1, 0.0, 0.5)),
    "leftFoot": ("leftLowerLeg", (0.1, 0.0, 0.08)),
    "rightUpperLeg": ("hips", (-0.1, 0.0, 0.95)), "rightLowerLeg": ("rightUpperLeg", (-0.1, 0.0, 0.5)),
    "rightFoot": ("rightLowerLeg", (-0.1, 0.0, 0.08)),
    "leftShoulder": ("chest", (0.05, 0.0, 1.45)), "leftUpperArm": ("leftShoulder", (0.18, 0.0, 1.45)),
    "leftLowerArm": ("leftUpperArm", (0.45, 0.0, 1.45)), "leftHand": ("leftLowerArm", (0.7, 0.0, 1.45)),
    "rightShoulder": ("chest", (-0.05, 0.0, 1.45)), "rightUpperArm": ("rightShoulder", (-0.18, 0.0, 1.45)),
    "rightLowerArm": ("rightUpperArm", (-0.45, 0.0, 1.45)), "rightHand": ("rightLowerArm", (-0.7, 0.0, 1.45)),
}
EXPRESSIONS = ("eyeBlinkLeft", "eyeBlinkRight", "jawOpen", "mouthSmileLeft", "mouthSmileRight", "mouthPucker",
               "browInnerUp")


def _stick_model() -> LinearModel:
    bones = list(SKELETON)
    heads = torch.tensor([SKELETON[b][1] for b in bones], dtype=torch.float32)
    corners = torch.tensor([[-0.03, -0.02, -0.03], [0.03, -0.02, -0.03], [0.03, -0.02, 0.03], [-0.03, -0.02, 0.03]])
    mean = (heads[:, None] + corners[None]).reshape(-1, 3)  # one quad in front of each joint, facing -y
    count = len(mean)
    uvs = (corners[:, [0, 2]] / 0.06 + 0.5).repeat(len(bones), 1) * 0.9 + 0.05
    head = bones.index("head")
    deltas = torch.zeros(len(EXPRESSIONS), count, 3)
    for e in range(len(EXPRESSIONS)):
        deltas[e, 4 * head + e % 4, 2] = -0.01 * (e + 1)  # each expression moves one head corner down
    topology = topology_from_polygons(
        polygon_sizes=torch.full((len(bones),), 4), polygon_vertices=torch.arange(count), uvs=uvs,
        polygon_uvs=torch.arange(count), num_vertices=count,
        skin_joints=torch.arange(len(bones)).repeat_interleave(4)[:, None], skin_weights=torch.ones(count, 1),
        joint_names=tuple(f"j_{b}" for b in bones),
        joint_parents=tuple(-1 if SKELETON[b][0] is None else bones.index(SKELETON[b][0]) for b in bones),
        expression_names=EXPRESSIONS, expression_deltas=deltas)
    basis = torch.zeros(2, count, 3)
    basis[0, :, 2] = 0.05  # taller
    joint_basis = torch.zeros(2, len(bones), 3)
    joint_basis[0, :, 2] = 0.05
    return LinearModel(mean=mean, basis=basis, lower=-torch.ones(2), upper=torch.ones(2), topology=topology,
                       joint_mean=heads, joint_basis=joint_basis, metadata={"source": "MakeHuman (test figure)"})


class StickHumanoid(LinearPrior):
    """A synthetic humanoid prior with a VRM-complete humanoid map (tests)."""

    name = "stick_humanoid"
    api_version = 1
    description = "Synthetic 19-joint humanoid (tests)."
    prompt_template = "{prompt}"
    humanoid_bones = {bone: f"j_{bone}" for bone in SKELETON}
    rig = "stick"
    rest_pose = "T"

    @dataclasses.dataclass
    class Config:
        seed: int = 0

    def load_model(self, config):
        return _stick_model(), "stick-1"


@pytest.fixture(scope="module")
def stick_run(tmp_path_factory):
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import write_run_outputs
    from morph.testing.tiny_prior import tiny_textures

    register_plugin("geometry", StickHumanoid)
    prior = StickHumanoid()
    coefficients = torch.tensor([0.5, 0.0])
    config = OmegaConf.create({"geometry": {"name": StickHumanoid.name}, "run": {"prompt": "a stick figure"}})
    folder = write_run_outputs(tmp_path_factory.mktemp("runs") / "stick", prior, coefficients,
                               box_inverse(coefficients, *prior.bounds), tiny_textures(prior.topology, size=16), None,
                               config, None, prior_name=StickHumanoid.name)
    yield folder, prior, coefficients
    unregister_plugin("geometry", StickHumanoid.name)


@pytest.fixture(scope="module")
def vrm_file(stick_run, tmp_path_factory):
    from morph.run.vrm import export_run_vrm

    return export_run_vrm(stick_run[0], tmp_path_factory.mktemp("vrm") / "stick.vrm", authors=["A. Tester"])


def _extension(path: Path) -> tuple[gl.GLTF2, dict]:
    gltf = gl.GLTF2.load_binary(str(path))
    return gltf, gltf.extensions["VRMC_vrm"]


def test_the_vrm_extension_names_bones_presets_and_licences(vrm_file, stick_run):
    gltf, vrm = _extension(vrm_file)
    assert "VRMC_vrm" in gltf.extensionsUsed and vrm["specVersion"] == "1.0"
    bones = {bone: gltf.nodes[entry["node"]].name for bone, entry in vrm["humanoid"]["humanBones"].items()}
    assert bones == StickHumanoid.humanoid_bones and set(VRM_REQUIRED_BONES) <= set(bones)
    for bone in bones:  # VRM's rest pose: joint nodes with translations only
        node = gltf.nodes[vrm["humanoid"]["humanBones"][bone]["node"]]
        assert node.rotation is None and node.scale is None
    meta = vrm["meta"]
    assert meta["name"] == "a stick figure" and meta["authors"] == ["A. Tester"] and meta["licenseUrl"] == VRM_LICENSE_URL
    assert "CC0 1.0" in meta["thirdPartyLicenses"] and "MakeHuman" in meta["thirdPartyLicenses"]
    presets = vrm["expressions"]["preset"]
    assert sorted(presets) == sorted(EXPRESSION_PRESETS) and len(presets) == 18
    targets = gltf.meshes[0].extras["targetNames"]
    binds = {preset: {(targets[b["index"]], b["weight"]) for b in entry["morphTargetBinds"]}
             for preset, entry in presets.items()}
    assert binds["aa"] == {("jawOpen", 0.9)}
    assert binds["blinkLeft"] == {("eyeBlinkLeft", 1.0)} and binds["blinkRight"] == {("eyeBlinkRight", 1.0)}
    assert binds["ou"] == {("jawOpen", 0.2), ("mouthPucker", 1.0)}
    assert binds["sad"] == {("browInnerUp", 1.0)}  # the asset lacks mouthFrown*: only what it has
    assert binds["neutral"] == set() and binds["lookUp"] == set()
    assert all(b["node"] == 0 and gltf.nodes[0].mesh == 0 for entry in presets.values() for b in entry["morphTargetBinds"])


def test_the_vrm_is_valid_gltf(vrm_file, tmp_path):
    glb = tmp_path / "stick.glb"  # the validator reads a VRM by its .glb name
    shutil.copyfile(vrm_file, glb)
    assert_valid_gltf(glb, skip=True)


def test_refusals(stick_run, tmp_path, vrm_file):
    from morph.export.vrm import write_vrm
    from morph.run.vrm import export_run_vrm

    folder, prior, coefficients = stick_run
    with pytest.raises(MorphError) as info:
        export_run_vrm(folder, tmp_path / "stick.glb")
    assert str(info.value) == f"{tmp_path / 'stick.glb'}: a VRM file ends in .vrm; give e.g. -o {tmp_path / 'stick.vrm'}"
    with pytest.raises(OutputExistsError):
        export_run_vrm(folder, vrm_file)
    verts, joints = prior.vertices(coefficients[None])[0], prior.joints(coefficients[None])[0]
    partial = {bone: joint for bone, joint in StickHumanoid.humanoid_bones.items() if bone not in ("leftFoot", "head")}
    with pytest.raises(MorphError) as info:
        write_vrm(tmp_path / "x.vrm", verts, prior.topology, None, joints, partial, {})
    assert str(info.value).startswith("the humanoid map lacks VRM's required bones ['head', 'leftFoot']; ")
    with pytest.raises(MorphError, match=r"\['hip'\] are not VRM 1.0 bone names"):
        write_vrm(tmp_path / "x.vrm", verts, prior.topology, None, joints, {**partial, "hip": "j_hips"}, {})
    assert not (tmp_path / "x.vrm").exists()


_PAGE = r"""<!doctype html><html><head>
""" + IMPORT_MAP + r"""
</head><body><pre id="out">pending</pre><script type="module">
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { VRMLoaderPlugin } from "@pixiv/three-vrm";
const out = document.getElementById("out");
try {
  const loader = new GLTFLoader();
  loader.register((parser) => new VRMLoaderPlugin(parser));
  const gltf = await loader.loadAsync("/stick.vrm");
  const vrm = gltf.userData.vrm;
  const mesh = [];
  vrm.scene.traverse((o) => { if (o.isMesh && o.morphTargetDictionary) mesh.push(o); });
  const influences = (name) => {
    vrm.expressionManager.resetValues();
    vrm.expressionManager.setValue(name, 1.0);
    vrm.expressionManager.update();
    const d = mesh[0].morphTargetDictionary;
    return Object.fromEntries(Object.keys(d).map((k) => [k, mesh[0].morphTargetInfluences[d[k]]]));
  };
  const bones = {};
  for (const bone of ["hips", "spine", "chest", "head", "leftUpperArm", "rightHand", "leftFoot"]) {
    const node = vrm.humanoid.getRawBoneNode(bone);
    bones[bone] = node ? node.name : null;
  }
  out.textContent = "RESULT " + JSON.stringify({
    metaVersion: vrm.meta.metaVersion, name: vrm.meta.name, authors: vrm.meta.authors,
    licenseUrl: vrm.meta.licenseUrl, thirdPartyLicenses: vrm.meta.thirdPartyLicenses, bones,
    expressions: vrm.expressionManager.expressions.map((e) => e.expressionName).sort(),
    aa: influences("aa"), blinkLeft: influences("blinkLeft"), neutral: influences("neutral"), meshes: mesh.length});
} catch (error) { out.textContent = "ERROR " + error; }
</script></body></html>
"""


@pytest.mark.slow  # Chromium starts in seconds
def test_three_vrm_loads_it_in_chromium(vrm_file, tmp_path):
    seen = run_page(tmp_path / "site", {"stick.vrm": vrm_file}, _PAGE)
    assert seen["metaVersion"] == "1" and seen["name"] == "a stick figure" and seen["authors"] == ["A. Tester"]
    assert seen["licenseUrl"] == VRM_LICENSE_URL and "CC0 1.0" in seen["thirdPartyLicenses"]
    assert seen["bones"] == {bone: f"j_{bone}" for bone in seen["bones"]}
    assert seen["expressions"] == sorted(EXPRESSION_PRESETS)
    assert seen["meshes"] >= 1
    assert np.isclose(seen["aa"]["jawOpen"], 0.9) and sum(seen["aa"].values()) == pytest.approx(0.9)
    assert seen["blinkLeft"]["eyeBlinkLeft"] == 1.0 and seen["blinkLeft"]["eyeBlinkRight"] == 0.0
    assert not any(seen["neutral"].values())
