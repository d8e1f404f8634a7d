"""Blender imports the GLB with its skeleton, the expression shape keys and the pc1… shape keys.

Runs Blender headless (``blender -b``) when it is on PATH (Debian: ``apt-get install blender``),
else skips. Blender's glTF importer turns glTF's y-up back into z-up, so its coordinates are
morph's world frame.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
import torch

from morph.export import component_shape_keys
from morph.testing.tiny_prior import TINY_EXPRESSION_NAMES, TinyPrior
from morph.testing.usd import write_prior_run

pytestmark = pytest.mark.slow  # Blender starts in a few seconds

_SCRIPT = r"""
import bpy, json, sys
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=sys.argv[sys.argv.index("--") + 1])
mesh = next(o for o in bpy.data.objects if o.type == "MESH")
armature = next((o for o in bpy.data.objects if o.type == "ARMATURE"), None)
blocks = mesh.data.shape_keys.key_blocks
basis = [tuple(p.co) for p in blocks["Basis"].data]
offsets = {k.name: max(max(abs(a - b) for a, b in zip(p.co, q)) for p, q in zip(k.data, basis)) for k in blocks}
print("RESULT " + json.dumps({"keys": [k.name for k in blocks], "bones": len(armature.data.bones) if armature else 0,
                              "groups": len(mesh.vertex_groups), "basis": basis, "offsets": offsets}))
"""



def test_blender_imports_the_glb_with_every_shape_key(tmp_path, blender):
    prior = TinyPrior()
    coefficients = torch.tensor([0.5, -0.3, 0.2, 0.1])
    folder = write_prior_run(tmp_path / "run", prior, "tiny", coefficients, shape_keys=3)
    script = tmp_path / "inspect.py"
    script.write_text(_SCRIPT)
    result = subprocess.run([blender, "-b", "--factory-startup", "--python", str(script), "--",
                             str(folder / "mesh.glb")], capture_output=True, text=True, timeout=300)
    line = next((x for x in result.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, result.stdout[-2000:] + result.stderr[-2000:]
    seen = json.loads(line[len("RESULT "):])
    assert seen["keys"] == ["Basis", *TINY_EXPRESSION_NAMES, "pc1", "pc2", "pc3"]
    assert seen["bones"] == len(prior.topology.joint_names) == seen["groups"]
    verts = prior.vertices(coefficients[None])[0].numpy()
    basis = np.array(seen["basis"])
    assert np.allclose(np.linalg.norm(basis[:, None] - verts[None], axis=2).min(axis=1), 0.0, atol=1e-5)
    for name, offsets in component_shape_keys(prior, 3).items():
        assert np.isclose(seen["offsets"][name], np.abs(offsets).max(), atol=1e-5)
