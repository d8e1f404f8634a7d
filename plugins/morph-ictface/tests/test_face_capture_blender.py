"""A Live Link Face take on an ictface run, through ``morph animate``, drives Blender's shape keys:
``jawOpen``, ``eyeBlinkLeft`` (and ``browInnerUp``, the sum of ICT's halves) hold the file's value
at every frame, one keyframe per captured frame at the capture's rate.

Runs Debian's Blender headless (``blender -b``) when it is on PATH, else skips (CI installs it and
sets ``MORPH_REQUIRE_BLENDER=1``, which turns the skip into a failure).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from morph.animation.livelink import LIVELINK_BLENDSHAPE_COLUMNS
from morph.testing.livelink import FRAMES, write_capture

pytestmark = pytest.mark.slow  # the real ICT model, morph animate's previews, Blender's start

_SCRIPT = r"""
import bpy, json, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=sys.argv[sys.argv.index("--") + 1])
mesh = next(o for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys)
key = mesh.data.shape_keys
curves = {}
for curve in key.animation_data.action.fcurves:
    name = curve.data_path.split('"')[1]  # key_blocks["jawOpen"].value
    points = [tuple(p.co) for p in curve.keyframe_points]
    curves[name] = {"frames": [p[0] for p in points], "values": [p[1] for p in points],
                    "evaluated": [curve.evaluate(p[0]) for p in points]}
scene = bpy.context.scene
print("RESULT " + json.dumps({"keys": [k.name for k in key.key_blocks], "curves": curves,
                              "fps": scene.render.fps / scene.render.fps_base}))
"""



def _ictface_run(folder, facekit_dir):
    """A complete ictface run folder (face + head/neck, a non-mean identity, small textures)."""
    from omegaconf import OmegaConf

    from morph.prior import box_inverse
    from morph.run.writer import plugins_lock, write_run_outputs
    from morph.testing.tiny_prior import tiny_textures
    from morph_ictface import ICTFacePrior

    config = OmegaConf.create({"geometry": {"name": "ictface", "path": str(facekit_dir),
                                            "submeshes": ["face", "head_neck"]}})
    prior = ICTFacePrior(ICTFacePrior.Config(path=str(facekit_dir), submeshes=["face", "head_neck"]))
    coefficients = torch.zeros(prior.num_coefficients)
    coefficients[:3] = torch.tensor([1.5, -2.0, 0.7])
    return write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, *prior.bounds),
                             tiny_textures(prior.topology, size=32), None, config, plugins_lock(config), None,
                             prior_name="ictface")


def test_a_live_link_take_drives_blenders_shape_keys_frame_by_frame(tmp_path, blender, facekit_dir,
                                                                    session_cache_dir):
    run = _ictface_run(tmp_path / "run", facekit_dir)
    values = write_capture(tmp_path / "take.csv")
    env = {**os.environ, "MORPH_CACHE_DIR": str(session_cache_dir), "MORPH_ICT_FACEKIT": str(facekit_dir)}
    result = subprocess.run([sys.executable, "-m", "morph_cli", "animate", str(run), str(tmp_path / "take.csv"),
                             "-o", str(tmp_path / "anim"), "--size", "32", "--sheet-frames", "2"],
                            capture_output=True, text=True, env=env, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]

    script = tmp_path / "inspect.py"
    script.write_text(_SCRIPT)
    result = subprocess.run([blender, "-b", "--factory-startup", "--python", str(script), "--",
                             str(tmp_path / "anim" / "mesh.glb")], capture_output=True, text=True, timeout=300)
    line = next((x for x in result.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, result.stdout[-2000:] + result.stderr[-2000:]
    seen = json.loads(line[len("RESULT "):])
    assert "tongueOut" not in seen["keys"] and {"jawOpen", "eyeBlinkLeft", "browInnerUp"} <= set(seen["keys"])
    for key, column in (("jawOpen", "JawOpen"), ("eyeBlinkLeft", "EyeBlinkLeft"), ("browInnerUp", "BrowInnerUp")):
        curve = seen["curves"][key]
        expected = values[:, LIVELINK_BLENDSHAPE_COLUMNS.index(column)]
        assert len(curve["values"]) == FRAMES, key  # one keyframe per captured frame
        assert np.allclose(curve["values"], expected, atol=1e-6), key
        assert np.allclose(curve["evaluated"], expected, atol=1e-6), key
        # keyframes at the capture's 60 fps on Blender's timeline (scene frames per second / 60 apart)
        assert np.allclose(np.diff(curve["frames"]), seen["fps"] / 60.0, atol=1e-3), key
    assert not np.any(seen["curves"]["eyeBlinkRight"]["values"])  # the other eye stays open
