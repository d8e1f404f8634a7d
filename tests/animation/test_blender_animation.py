"""Debian's Blender imports each animated GLB: its evaluated mesh at a frame is morph's skinning of that frame.

Runs ``blender -b`` when it is on PATH (Debian: ``apt-get install blender``), else skips
(``MORPH_REQUIRE_BLENDER=1`` makes a missing Blender a failure, as in CI). Blender's glTF
importer turns glTF's y-up back into z-up, so world coordinates in Blender are morph's world
frame, and it keys glTF time t at frame t · fps of the scene: the script sets the scene's fps to
the clip's first, so Blender's frame k is the clip's frame k. Blender splits vertices at UV
seams as the GLB does, so its vertices are matched to morph's by their rest positions.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.export import write_glb
from morph.testing.blender import EVALUATED_POINTS, run_blender_script
from morph.testing.validators import assert_valid_gltf
from morph.testing.tiny_prior import TinyPrior, tiny_textures

from .clips import swing_clip
from .runs import write_body_run
from .conftest import RIGS

pytestmark = pytest.mark.slow  # Blender starts in a few seconds; the body has 13,718 vertices

_SCRIPT = r"""
import bpy, json, sys
args = json.loads(sys.argv[sys.argv.index("--") + 1])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps, scene.render.fps_base = args["fps"], 1.0
bpy.ops.import_scene.gltf(filepath=args["path"])
mesh = next(o for o in bpy.data.objects if o.type == "MESH")
armature = next((o for o in bpy.data.objects if o.type == "ARMATURE"), None)
rest = [tuple(mesh.matrix_world @ v.co) for v in mesh.data.vertices]
""" + EVALUATED_POINTS + r"""
frames, hips, keys = {}, {}, {}
for frame in args["frames"]:
    scene.frame_set(frame)
    if frame in args["point_frames"]:
        frames[frame] = points([mesh])[mesh.name]
    if armature is not None and args["root"]:
        bone = armature.pose.bones[args["root"]]
        hips[frame] = tuple(armature.matrix_world @ bone.head)
    if mesh.data.shape_keys is not None:
        keys[frame] = {k.name: k.value for k in mesh.data.shape_keys.key_blocks if k.name != "Basis"}
print("RESULT " + json.dumps({"rest": rest, "frames": frames, "hips": hips, "keys": keys,
                              "actions": [a.name for a in bpy.data.actions]}))
"""



def run_blender(blender, tmp_path, glb, fps: float, frames: list[int], root: str = "",
                point_frames: list[int] | None = None) -> dict:
    """Blender's view of ``glb`` at ``frames``: hips and shape-key values at each, the evaluated vertices at
    ``point_frames`` (default: every one of ``frames``; ~14,000 vertices a frame is most of the answer's size)."""
    arguments = {"path": str(glb), "fps": int(round(fps)), "frames": frames, "root": root,
                 "point_frames": frames if point_frames is None else point_frames}
    seen = run_blender_script(blender, tmp_path / "evaluate.py", _SCRIPT, arguments, timeout=600)
    seen["frames"] = {int(k): np.array(v) for k, v in seen["frames"].items()}
    seen["hips"] = {int(k): np.array(v) for k, v in seen["hips"].items()}
    seen["keys"] = {int(k): v for k, v in seen["keys"].items()}
    seen["rest"] = np.array(seen["rest"])
    return seen


def nearest_vertices(points: np.ndarray, rest: np.ndarray, chunk: int = 1024) -> tuple[np.ndarray, float]:
    """Index of the nearest rest vertex of each point, and the largest such distance (brute force, chunked).

    points [P, 3], rest [N, 3], world frame. ``torch.cdist`` on float64 coordinate differences (not its
    matrix-product shortcut, which loses ~0.3 mm near zero distance in float32): a 13,718-vertex body against
    itself takes ~3 s on one core, where numpy's broadcast ``norm`` took ~30 s (no k-d tree: scipy is no
    dependency of morph). The distance is recomputed in float64 from the chosen pairs.
    """
    table = torch.as_tensor(np.asarray(rest, np.float64))
    index = np.empty(len(points), dtype=np.int64)
    for start in range(0, len(points), chunk):
        block = torch.as_tensor(np.asarray(points[start:start + chunk], np.float64))
        index[start:start + chunk] = torch.cdist(block, table, compute_mode="donot_use_mm_for_euclid_dist") \
            .argmin(dim=1).numpy()
    worst = float(np.linalg.norm(np.asarray(points, np.float64) - np.asarray(rest, np.float64)[index], axis=1)
                  .max(initial=0.0))
    return index, worst


def _asset(rig, body_priors):
    if rig == "tiny":
        prior = TinyPrior()
        return prior, torch.tensor([0.5, -0.3, 0.2, 0.1]), "", tiny_textures(prior.topology)
    prior, _ = body_priors(rig)
    coefficients = 0.6 * prior.bounds[1].detach().float()  # not the mean: the skeleton is placed for this shape
    return prior, coefficients, rig, None


@pytest.mark.parametrize("rig", ["tiny", *RIGS])
def test_blender_plays_the_glb_as_morph_skins_it(rig, blender, body_priors, tmp_path):
    prior, coefficients, _, textures = _asset(rig, body_priors)
    target = asset_target(prior, coefficients)
    clip = swing_clip(target, frames=11, fps=24.0, travel=0.5)
    rest = rest_vertices(prior, coefficients)
    glb = write_glb(tmp_path / "mesh.glb", rest, prior.topology, textures, target.rest_heads, animation=clip)
    root = target.joint_names[target.joint_parents.index(-1)]
    frames = [0, clip.num_frames // 2, clip.num_frames - 1]
    seen = run_blender(blender, tmp_path, glb, clip.fps, frames, root)
    match, distance = nearest_vertices(seen["rest"], rest)
    assert distance < 1e-6  # Blender's rest mesh is the asset, seam copies included
    expected = posed_vertices(rest, prior.topology, clip, target, frames)
    errors = [float(np.abs(seen["frames"][f] - expected[k][match]).max()) for k, f in enumerate(frames)]
    print(f"Blender vs morph skinning, {rig}: max vertex error per frame {[f'{e * 1000:.4f} mm' for e in errors]}")
    assert max(errors) < 1e-4, errors
    assert np.abs(expected[-1] - rest).max() > 0.05  # the pose is far from the rest
    heads = target.rest_heads[target.joint_parents.index(-1)]
    for f in frames:  # the hips travel as the clip says
        np.testing.assert_allclose(seen["hips"][f], heads + clip.root_translation[f], atol=1e-5)
    assert np.linalg.norm(seen["hips"][frames[-1]] - seen["hips"][0]) > 0.45


def test_a_face_capture_drives_the_body_shape_keys_in_blender(blender, body_priors, tmp_path, monkeypatch):
    """``morph animate`` with a Live Link Face CSV on a body run: Blender's jawOpen and eyeBlinkLeft per frame."""
    from morph.animation.animate import animate_run, load_clip
    from morph.export.usd_check import validate_usd

    from .motion_files import write_livelink_csv

    prior, settings = body_priors("anny")
    monkeypatch.setenv("MORPH_CACHE_DIR", os.environ.get("MORPH_CACHE_DIR") or str(tmp_path / "cache"))
    run = write_body_run(tmp_path / "run", prior, settings, 0.3 * prior.bounds[0].detach().float())
    frames = 12
    jaw = 0.5 - 0.5 * np.cos(np.linspace(0, 2 * np.pi, frames))
    blink = (np.arange(frames) % 4 == 0).astype(float)
    capture = write_livelink_csv(tmp_path / "capture.csv", {"eyeBlinkLeft": blink, "jawOpen": jaw})
    result = animate_run(run, capture, tmp_path / "face", size=64)
    clip = load_clip(tmp_path / "face" / "clip.npz")
    assert set(clip.expression_names) == {"jawOpen", "eyeBlinkLeft"}
    assert_valid_gltf(tmp_path / "face" / "mesh.glb")
    assert validate_usd(tmp_path / "face" / "mesh.usdc") == []
    seen = run_blender(blender, tmp_path, tmp_path / "face" / "mesh.glb", clip.fps, list(range(frames)),
                       point_frames=[6])  # the keys at every frame, the mesh at the one compared below
    for f in range(frames):
        keys = seen["keys"][f]
        assert keys["jawOpen"] == pytest.approx(jaw[f], abs=1e-5)
        assert keys["eyeBlinkLeft"] == pytest.approx(blink[f], abs=1e-5)
        assert keys["mouthSmileLeft"] == 0.0 and keys["pc1"] == 0.0  # undriven targets stay at rest
    assert result.document["expressions"]["driven"] == list(clip.expression_names)
    # the evaluated mesh opens the jaw as morph does
    target = asset_target(prior, 0.3 * prior.bounds[0].detach().float())
    rest = rest_vertices(prior, 0.3 * prior.bounds[0].detach().float())
    expected = posed_vertices(rest, prior.topology, clip, target, [6])[0]
    match, _ = nearest_vertices(seen["rest"], rest)
    error = float(np.abs(seen["frames"][6] - expected[match]).max())
    print(f"Blender vs morph, face capture frame 6 on the body: max vertex error {error * 1000:.4f} mm")
    assert error < 1e-4 and np.abs(expected - rest).max() > 0.005
