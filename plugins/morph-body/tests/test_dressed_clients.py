"""A dressed real body in real clients, and the poke-through check on a fast subset.

The body is the quick build of the body prior (``small_body_prior``) wearing a suit, shoes, short hair and
eyebrows (MakeHuman's real files: ``$MORPH_MAKEHUMAN_ASSETS``), written the way ``morph run`` writes a run
(``write_run_outputs``): the Khronos validator and ``pxr.UsdValidation`` report no errors, Blender
imports one object per layer on one armature and a posed shoulder moves body and shirt together, and a
dressed walk (``morph animate RUN walk.json``) played in Blender moves every layer with the body.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from morph.testing.blender import EVALUATED_POINTS, run_blender_script
from morph_body.testing import require_makehuman_assets

pytestmark = pytest.mark.slow

OUTFIT = ["male_casualsuit01", "shoes01", "short02", "eyebrow001"]


@pytest.fixture(scope="module")
def dressed_run(small_body_prior, tmp_path_factory):
    """(run folder, dressed prior) of the small body prior wearing :data:`OUTFIT`, at a non-zero shape."""
    require_makehuman_assets()
    from omegaconf import OmegaConf

    from morph.layers import dress
    from morph.prior import box_inverse
    from morph.run.writer import plugins_lock, write_run_outputs
    from morph.testing.tiny_prior import tiny_textures
    from morph_body.testing import SMALL

    dressed = dress(small_body_prior, OUTFIT)
    lower, upper = small_body_prior.bounds
    coefficients = 0.3 * upper
    config = OmegaConf.create({"geometry": {"name": "body", **SMALL, "wear": list(OUTFIT)},
                               "run": {"seed": 0, "prompt": "a man"}, "optim": {"clip_box": True}})
    folder = tmp_path_factory.mktemp("dressed") / "run"
    field_state = {"encoding.table": torch.arange(8, dtype=torch.float32)}
    write_run_outputs(folder, dressed, coefficients, box_inverse(coefficients, lower, upper),
                      tiny_textures(dressed.topology, seed=0), field_state, config, plugins_lock(config), None)
    return folder, dressed


def test_the_khronos_validator_reports_no_errors_on_the_dressed_glb(dressed_run):
    import pygltflib

    from morph.testing.validators import assert_valid_gltf

    folder, _ = dressed_run
    assert_valid_gltf(folder / "mesh.glb")
    gltf = pygltflib.GLTF2.load_binary(str(folder / "mesh.glb"))
    names = [node.name for node in gltf.nodes if node.mesh is not None]
    assert names == ["body", *OUTFIT] and {gltf.nodes[i].skin for i, n in enumerate(gltf.nodes)
                                           if n.mesh is not None} == {0}


def test_usd_validation_reports_no_errors_and_one_mesh_per_layer(dressed_run):
    from morph.export import read_usd_meshes, validate_usd

    folder, _ = dressed_run
    assert validate_usd(folder / "mesh.usdc") == []
    assert list(read_usd_meshes(folder / "mesh.usdc")) == ["body", *OUTFIT]


_BLENDER_SCRIPT = r"""
import bpy, json, sys
arguments = json.loads(sys.argv[sys.argv.index("--") + 1])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=arguments["path"])
armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
""" + EVALUATED_POINTS + r"""
def moved(before, after):
    return {name: [max(abs(a - b) for a, b in zip(p, q)) for p, q in zip(before[name], after[name])]
            for name in before}

scene = bpy.context.scene
if arguments.get("frames"):
    first, second = arguments["frames"]
    scene.frame_set(first)
    before = points(meshes)
    scene.frame_set(second)
    after = points(meshes)
else:
    before = points(meshes)
    bone = armatures[0].pose.bones[arguments["bone"]]
    bone.rotation_mode = "XYZ"
    bone.rotation_euler = (0.0, 0.0, 0.8)
    bpy.context.view_layer.update()
    after = points(meshes)
shift = moved(before, after)
if arguments.get("points"):
    with open(arguments["points"], "w") as handle:
        json.dump({"before": before, "after": after}, handle)
print("RESULT " + json.dumps({
    "armatures": len(armatures), "meshes": sorted(o.name for o in meshes),
    "parents": {o.name: o.parent.name if o.parent else None for o in meshes},
    "deformers": {o.name: [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object] for o in meshes},
    "max_moved": {name: max(s) for name, s in shift.items()},
    "share_moved": {name: sum(v > 0.02 for v in s) / len(s) for name, s in shift.items()}}))
"""


def _blender(blender, tmp_path, arguments: dict) -> dict:
    return run_blender_script(blender, tmp_path / "inspect.py", _BLENDER_SCRIPT, arguments)


def test_blender_imports_one_object_per_layer_and_a_shoulder_moves_body_and_shirt(dressed_run, tmp_path, blender):
    folder, dressed = dressed_run
    upper_arm = dict(dressed.humanoid_bones)["leftUpperArm"]
    seen = _blender(blender, tmp_path, {"path": str(folder / "mesh.glb"), "bone": upper_arm})
    assert seen["armatures"] == 1 and seen["meshes"] == sorted(["body", *OUTFIT])
    (armature,) = set(seen["parents"].values())
    assert armature is not None and all(d == [armature] for d in seen["deformers"].values())
    # the upper arm turned 0.8 rad: the hand moves tens of cm, the sleeve with it; the shoes stay put
    assert seen["max_moved"]["body"] > 0.1 and seen["max_moved"]["male_casualsuit01"] > 0.1
    assert seen["max_moved"]["shoes01"] < 1e-4


def test_a_dressed_walk_played_in_blender_moves_every_layer_with_the_body(dressed_run, tmp_path, blender):
    from morph.animation.animate import animate_run
    from morph_body.dress_check import nearest_vertex, walk_cycle_path

    folder, _ = dressed_run
    animate_run(folder, walk_cycle_path(), tmp_path / "walk", size=32, frames="0:13")
    glb = next((tmp_path / "walk").glob("*.glb"))
    seen = _blender(blender, tmp_path, {"path": str(glb), "frames": [0, 12], "points": str(tmp_path / "p.json")})
    assert seen["meshes"] == sorted(["body", *OUTFIT])
    assert seen["max_moved"]["body"] > 0.2  # half a stride in 12 frames: the body travels ~0.3 m
    points = json.loads((tmp_path / "p.json").read_text())
    for layer in OUTFIT:
        # a layer vertex within 3 cm of the drawn skin (or of another layer where the skin is hidden: the shoes
        # meet the trouser hems) travels as that surface does: a stance shoe stays planted with its foot
        others = [name for name in points["before"] if name != layer]
        around0, around1 = (np.concatenate([np.asarray(points[key][name]) for name in others])
                            for key in ("before", "after"))
        layer0, layer1 = (np.asarray(points[key][layer]) for key in ("before", "after"))
        distance, nearest = nearest_vertex(layer0, around0)
        near = distance < 0.03
        assert near.sum() >= 20, (layer, int(near.sum()))
        gap = np.linalg.norm((layer1 - layer0) - (around1 - around0)[nearest], axis=1)[near]
        assert np.median(gap) < 0.01 and np.percentile(gap, 95) < 0.03, (layer, np.percentile(gap, [50, 95, 100]))
        assert np.linalg.norm((layer1 - layer0).mean(axis=0)) > 0.2  # and the whole layer walks on


def test_poke_through_on_a_fast_subset_stays_where_it_was_measured(rig_prior):
    """3 shapes (the two height extremes first) and 4 walk frames on game_engine, one suit and one pair of shoes,
    lifted off the skin by the default geometry.clearance and the skin tucked under them (geometry.tuck_skin),
    the suit once more untucked, and once as its binding puts it.

    Measured (2026-12-25, the quick build; docs/guides/assets.md "Checks"): male_casualsuit01 lifted and tucked
    at most 0.22 % of its ~520 covered skin vertices poking (mean 0.14 %; untucked 0.22 %, mean 0.17 %), 0.75 %
    unlifted (mean 0.49 %: the neck under the collar, the wrists under the cuffs), shoes01 0 %. Bounds: 0.5 %
    (issue #30's target) for both, the tuck must not raise the suit's mean and the lift must lower it, so a
    fitter, skinning, delete-rule, clearance or tuck change that lets the skin through the cloth fails, and
    float noise does not."""
    require_makehuman_assets()
    from morph_body.dress_check import check_layers

    prior = rig_prior("game_engine")
    rows = {row.name: row for row in check_layers(prior, ["male_casualsuit01", "shoes01"], shapes=3, frames=4)}
    suit, shoes = rows["male_casualsuit01"], rows["shoes01"]
    assert suit.poses == shoes.poses == 7
    assert suit.covered_mean > 300 and shoes.covered_mean > 20  # the check sees the skin under the cloth
    assert suit.max_share <= 0.005, suit
    assert shoes.max_share <= 0.005, shoes
    untucked = check_layers(prior, ["male_casualsuit01"], shapes=3, frames=4, tuck_skin=False)[0]
    assert suit.mean_share <= untucked.mean_share + 1e-9, (suit, untucked)
    unlifted = check_layers(prior, ["male_casualsuit01"], shapes=3, frames=4, clearance=0.0)[0]
    assert unlifted.mean_share > untucked.mean_share, (unlifted, untucked)


def test_the_poke_share_counts_skin_outside_every_sheet_of_the_layer():
    """A sphere of skin inside a sphere of cloth 1 cm out: nothing pokes; one skin vertex pushed 5 mm past the
    cloth pokes: 1 of the 162 covered; with a second cloth sheet (a lining) 3 mm under the skin the skin is
    still inside the outer sheet, and pokes only where it is outside both."""
    import trimesh

    from morph_body.dress_check import poke_share, ray_pairs

    skin = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    cloth = trimesh.creation.icosphere(subdivisions=2, radius=0.11)
    body, layer, faces = np.asarray(skin.vertices, float), np.asarray(cloth.vertices, float), np.asarray(cloth.faces)
    everyone = np.arange(len(body))
    pairs = ray_pairs(body, layer, faces, everyone)
    args = (faces, np.asarray(skin.faces), everyone, pairs)
    assert poke_share(body, layer, *args) == (0.0, 162)
    poking = body.copy()
    poking[0] *= 1.15  # 0.115 from the centre, past the cloth's 0.11
    assert poke_share(poking, layer, *args) == (pytest.approx(1 / 162), 162)
    lining = np.asarray(trimesh.creation.icosphere(subdivisions=2, radius=0.097).vertices, float)
    doubled, doubled_faces = np.concatenate([layer, lining]), np.concatenate([faces, faces + len(layer)])
    doubled_args = (doubled_faces, np.asarray(skin.faces), everyone, ray_pairs(body, doubled, doubled_faces, everyone))
    assert poke_share(body, doubled, *doubled_args) == (0.0, 162)
    assert poke_share(poking, doubled, *doubled_args) == (pytest.approx(1 / 162), 162)
