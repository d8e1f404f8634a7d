"""``export.rest_pose=T``: every output of a body run re-bound to a T pose (``morph.animation.rest_pose``).

What a user notices, measured on the files: the upper arms level (±2°) and the ankles under the
hips on every rig; the feet still on the ground; OBJ, GLB and USD holding the same rest; shape keys
and expressions that add in the T rest as the A-rest ones posed to T; the validators' 0 errors;
``run.json`` saying so; ``morph animate`` on a T-rest run putting every joint where the A-rest
run puts it; ``morph vrm`` resting in T in three-vrm; ``morph edit`` keeping the setting.
"""

from __future__ import annotations

import contextlib
import json
import socket

import numpy as np
import pytest
import torch

from morph.animation.animate import animate_run, load_clip
from morph.animation.asset import asset_at_rest, asset_target, posed_vertices, rest_vertices
from morph.animation.clip import Clip
from morph.rigs.humanoid import arm_angle_deg
from morph.animation.rest_pose import t_pose_rotations
from morph.animation.rotations import matrix_quaternions
from morph.animation.skinning import joint_world_transforms, skin_vertices
from morph.export import write_glb
from morph.testing.validators import assert_valid_gltf
from morph.io.gltf import read_glb
from morph.io.obj import read_obj
from morph.export.shape_keys import component_shape_keys
from morph.export.usd_check import read_usd, usd_posed_points, validate_usd

from tests.export.three_vrm import IMPORT_MAP, run_page

from .clips import swing_clip
from .conftest import RIGS
from .runs import write_body_run

_SIDES = ("left", "right")


@pytest.fixture(scope="module")
def body_runs(body_priors, tmp_path_factory):
    """(rig, rest pose) -> (run folder, prior, coefficients), written on first use."""
    written = {}

    def get(rig: str, rest_pose: str):
        if (rig, rest_pose) not in written:
            prior, settings = body_priors(rig)
            coefficients = 0.4 * prior.bounds[1].detach().float()
            folder = tmp_path_factory.mktemp(f"{rig}-{rest_pose}") / "run"
            write_body_run(folder, prior, settings, coefficients, rest_pose=rest_pose)
            written[rig, rest_pose] = (folder, prior, coefficients)
        return written[rig, rest_pose]
    return get


def _bone(joints: np.ndarray, names, humanoid, bone: str, child: str) -> np.ndarray:
    index = {name: i for i, name in enumerate(names)}
    return joints[index[humanoid[child]]] - joints[index[humanoid[bone]]]


@pytest.mark.parametrize("rig", RIGS)
def test_t_rest_levels_the_upper_arms_and_stands_the_ankles_under_the_hips(rig, body_runs):
    folder, prior, coefficients = body_runs(rig, "T")
    glb = read_glb(folder / "mesh.glb")
    humanoid = prior.humanoid_bones
    for side in _SIDES:
        arm = _bone(glb.joints_world, glb.joint_names, humanoid, f"{side}UpperArm", f"{side}LowerArm")
        angle = np.degrees(np.arcsin(arm[2] / np.linalg.norm(arm)))   # shoulder -> elbow, from level
        assert abs(angle) <= 2.0, f"{rig} {side} upper arm {angle:.2f}° from level"
        assert np.sign(arm[0]) == (1 if side == "left" else -1)      # out to its own side (+x is the left)
        leg = _bone(glb.joints_world, glb.joint_names, humanoid, f"{side}UpperLeg", f"{side}Foot")
        assert abs(leg[0]) < 1e-3, f"{rig} {side} ankle {leg[0] * 1000:.1f} mm beside its hip joint"
    rig_rest = asset_target(prior, coefficients)  # the rig's own rest, the default, is MakeHuman's A
    assert arm_angle_deg(rig_rest.rest_heads, rig_rest.joint_names, humanoid) > 40.0
    usd = read_usd(folder / "mesh.usdc")
    obj = read_obj(folder / "mesh.obj").world_vertices()
    np.testing.assert_allclose(usd.points, obj, atol=1e-5)                   # one rest mesh in every file
    assert abs(usd.points[:, 2].min() - rest_vertices(prior, coefficients)[:, 2].min()) < 1e-3  # feet on the ground
    assert read_usd(folder / "mesh.usdc").joint_names == glb.joint_names


def test_t_rest_files_are_valid_and_say_so(body_runs):
    folder, _, _ = body_runs("anny", "T")
    assert json.loads((folder / "run.json").read_text())["export"] == {"rest_pose": "T"}
    assert validate_usd(folder / "mesh.usdc") == []
    report = assert_valid_gltf(folder / "mesh.glb", skip=True)


def _posed_to_t(prior, coefficients, points: np.ndarray) -> np.ndarray:
    """[N, 3] A-rest points posed to the T rest by the skinning module itself (not the re-binding code)."""
    target = asset_target(prior, coefficients)
    world = t_pose_rotations(target)
    parents = [world[p] if p >= 0 else np.eye(3) for p in target.joint_parents]
    local = np.stack([parent.T @ rotation for parent, rotation in zip(parents, world)])  # R_parentᵀ R_j
    pose = Clip(fps=1.0, joint_names=target.joint_names, rotations=matrix_quaternions(local)[None],
                root_translation=np.zeros((1, 3)))
    topology = prior.topology
    weights = topology.skin_weights.double().numpy()
    return skin_vertices(points, topology.skin_joints.numpy(), weights / weights.sum(1, keepdims=True),
                         joint_world_transforms(pose, target), target.rest_heads)[0]


def test_shape_keys_on_the_t_rest_are_the_a_rest_keys_posed_to_t(body_runs):
    folder, prior, coefficients = body_runs("anny", "T")
    base = rest_vertices(prior, coefficients)
    posed_base = _posed_to_t(prior, coefficients, base)
    keys = component_shape_keys(prior, 2)
    topology = prior.topology
    keys["jawOpen"] = topology.expression_deltas[topology.expression_names.index("jawOpen")].double().numpy()
    usd = read_usd(folder / "mesh.usdc")
    lift = usd.points[:, 2].min() - posed_base[:, 2].min()  # the T rest stands on the ground: one lift for all
    np.testing.assert_allclose(usd.points, posed_base + [0.0, 0.0, lift], atol=1e-5)
    glb = read_glb(folder / "mesh.glb")
    for name, delta in keys.items():
        expected = _posed_to_t(prior, coefficients, base + delta) - posed_base   # posed(v + δ) − posed(v)
        assert np.abs(usd.blend_shape_offsets[usd.blend_shapes.index(name)] - expected).max() < 1e-4, name
        primitive = glb.primitives[0]
        nearest = np.argmin(np.linalg.norm(primitive.positions_world[:50, None] - usd.points[None], axis=-1), axis=1)
        target = primitive.targets[glb.target_names.index(name), :50]
        assert np.abs(target - expected[nearest]).max() < 1e-4, name
        assert np.abs(expected).max() > 1e-3  # a key that moves something: the comparison can fail


def _blended(prior, coefficients) -> np.ndarray:
    """[N] whether a vertex is skinned by joints the T pose moves differently (re-binding changes its motion)."""
    rebound = asset_at_rest(prior, coefficients, "T").rebinding
    moves = np.concatenate([rebound.rotations.reshape(-1, 9), rebound.heads_to - np.einsum(
        "jab,jb->ja", rebound.rotations, rebound.heads_from)], axis=1)   # [J, 12]: M_j x = R_j x + t_j
    joints, weights = prior.topology.skin_joints.numpy(), prior.topology.skin_weights.numpy()
    first = moves[joints[:, 0]]
    differs = [(weights[:, s] > 0) & (np.abs(moves[joints[:, s]] - first).max(axis=1) > 1e-9)
               for s in range(joints.shape[1])]
    return np.any(differs, axis=0)


@pytest.mark.slow  # two animation folders of the body, with previews
def test_a_clip_on_a_t_rest_run_moves_joints_and_vertices_as_on_the_a_rest_run(body_runs, tmp_path):
    a_run, prior, coefficients = body_runs("anny", "A")
    t_run, _, _ = body_runs("anny", "T")
    target = asset_target(prior, coefficients)
    clip = swing_clip(target, frames=6, fps=30.0, travel=0.4, expressions={"jawOpen": (0.0, 1.0)})
    write_glb(tmp_path / "motion.glb", rest_vertices(prior, coefficients), prior.topology, None, target.rest_heads,
              animation=clip)
    for run, name in ((a_run, "a"), (t_run, "t")):
        animate_run(run, tmp_path / "motion.glb", tmp_path / name, size=16, sheet_columns=2)
    assert json.loads((tmp_path / "t" / "animation.json").read_text())["rest_pose"] == "T"
    on_a, on_t = asset_at_rest(prior, coefficients, "A"), asset_at_rest(prior, coefficients, "T")
    clip_a, clip_t = load_clip(tmp_path / "a" / "clip.npz"), load_clip(tmp_path / "t" / "clip.npz")
    joints_a = joint_world_transforms(clip_a, on_a.target)[..., :3, 3]
    joints_t = joint_world_transforms(clip_t, on_t.target)[..., :3, 3]
    assert np.abs(joints_a - joints_t).max() < 1e-3                        # every joint, every frame, within 1 mm
    verts_a = posed_vertices(on_a.vertices, on_a.topology, clip_a, on_a.target)
    verts_t = posed_vertices(on_t.vertices, on_t.topology, clip_t, on_t.target)
    error = np.linalg.norm(verts_a - verts_t, axis=-1).max(axis=0)         # [N] worst frame per vertex
    blended = _blended(prior, coefficients)
    assert error[~blended].max() < 1e-3    # vertices skinned by joints the T pose moves alike: the same, within 1 mm
    # vertices blended across the shoulders, elbows and hips move as a T-bound skin does: measured
    # 92.6% of the vertices within 1 mm, the rest up to 23 mm under this ±35° swing (docs: Animation, Rest pose)
    assert (error < 1e-3).mean() > 0.85 and error.max() < 0.03
    assert np.abs(usd_posed_points(tmp_path / "t" / "mesh.usdc", 3) - verts_t[3]).max() < 1e-4  # the file plays it
    from morph.view.animation_view import AnimationView

    with _viewer() as server:  # morph view plays the T-rest folder as its files do
        view = AnimationView(server, tmp_path / "t")
        view.show_frame(3)
        np.testing.assert_allclose(view.scene.served_vertices, verts_t[3], atol=1e-5)
        view.close()


def test_vrm_and_edit_keep_the_t_rest(body_runs, tmp_path):
    from morph.run.editing import edit_run
    from morph.run.vrm import export_run_vrm

    folder, prior, coefficients = body_runs("anny", "T")
    humanoid = prior.humanoid_bones
    export_run_vrm(folder, tmp_path / "t.vrm")
    vrm = read_glb(tmp_path / "t.vrm")
    assert abs(arm_angle_deg(vrm.joints_world, vrm.joint_names, humanoid)) < 2.0
    edited = edit_run(folder, {"pc1": -0.5}, tmp_path / "edited").folder
    glb = read_glb(edited / "mesh.glb")
    assert abs(arm_angle_deg(glb.joints_world, glb.joint_names, humanoid)) < 2.0
    assert json.loads((edited / "run.json").read_text())["export"] == {"rest_pose": "T"}


def test_a_face_prior_refuses_a_t_rest_in_one_line():
    from morph.config import default_plugin
    from morph.errors import ConfigError, MorphError

    try:
        face = default_plugin("geometry", "ictface")
    except MorphError as exc:
        pytest.skip(f"ictface prior unavailable: {exc}")
    with pytest.raises(ConfigError) as info:
        asset_at_rest(face, torch.zeros(face.num_coefficients), "T", "ictface")
    assert str(info.value) == ("export.rest_pose=T raises a skeleton's arms, but prior 'ictface' has no skeleton; "
                               "use export.rest_pose=A (the default) with it, or a rigged prior such as body")
    assert asset_at_rest(face, torch.zeros(face.num_coefficients), "A").joints is None  # A: as before


_VRM_PAGE = r"""<!doctype html><html><head>
""" + IMPORT_MAP + r"""
</head><body><pre id="out">pending</pre><script type="module">
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { VRMLoaderPlugin } from "@pixiv/three-vrm";
import { Vector3 } from "three";
const out = document.getElementById("out");
try {
  const result = {};
  for (const name of ["a", "t"]) {
    const loader = new GLTFLoader();
    loader.register((parser) => new VRMLoaderPlugin(parser));
    const vrm = (await loader.loadAsync(`/${name}.vrm`)).userData.vrm;
    vrm.humanoid.resetNormalizedPose();
    vrm.update(0);
    vrm.scene.updateMatrixWorld(true);
    const at = (bone) => vrm.humanoid.getNormalizedBoneNode(bone).getWorldPosition(new Vector3()).toArray();
    result[name] = Object.fromEntries(["leftUpperArm", "leftLowerArm", "rightUpperArm", "rightLowerArm"].map(
      (bone) => [bone, at(bone)]));
  }
  out.textContent = "RESULT " + JSON.stringify(result);
} catch (error) { out.textContent = "ERROR " + error; }
</script></body></html>
"""


@pytest.mark.slow  # Chromium
def test_three_vrm_rests_a_t_rest_vrm_in_a_t(body_runs, tmp_path):
    from morph.run.vrm import export_run_vrm

    files = {}
    for rest_pose in ("A", "T"):
        folder, _, _ = body_runs("anny", rest_pose)
        files[f"{rest_pose.lower()}.vrm"] = export_run_vrm(folder, tmp_path / f"{rest_pose}.vrm")
    seen = run_page(tmp_path / "site", files, _VRM_PAGE)
    for side in _SIDES:  # the normalized humanoid's rest, shoulder -> elbow (glTF: y is up)
        below = {}
        for name in ("a", "t"):
            arm = np.subtract(seen[name][f"{side}LowerArm"], seen[name][f"{side}UpperArm"])
            below[name] = np.degrees(np.arcsin(-arm[1] / np.linalg.norm(arm)))
        assert abs(below["t"]) <= 2.0 and below["a"] > 40.0, (side, below)  # T level; A, the default, 47° down


@contextlib.contextmanager
def _viewer():
    """A running ``morph view`` server on a free port."""
    pytest.importorskip("viser", reason="the viewer needs viser: pip install -r requirements.txt")
    from morph.view.server import start_server

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = start_server(port=port)
    try:
        yield server
    finally:
        server.stop()


def test_the_viewer_shows_a_t_rest_run_in_its_t_rest(body_runs):
    from morph.view.run_view import RunView

    folder, prior, coefficients = body_runs("anny", "T")
    with _viewer() as server:
        view = RunView(server, folder)
        asset = asset_at_rest(prior, coefficients, "T")
        np.testing.assert_allclose(view.scene.served_vertices, asset.vertices, atol=1e-5)
        assert abs(arm_angle_deg(view.scene.joints_world, asset.target.joint_names, prior.humanoid_bones)) < 2.0
        view.set_expression("jawOpen", 1.0)  # added at A, shown where the T rest's morph target puts it
        jaw = asset.topology.expression_deltas[asset.topology.expression_names.index("jawOpen")].numpy()
        np.testing.assert_allclose(view.scene.served_vertices, asset.vertices + jaw, atol=1e-5)
        view.close()
