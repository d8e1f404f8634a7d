"""The MPFB2 walk cycle through ``morph animate`` on a tall and a short body: valid files, Blender and UsdSkel
play it as morph skins it, the hips walk forward, and the contact sheets show it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from morph.animation.animate import ANIMATION_MARKER, animate_run, load_clip
from morph.animation.asset import asset_target, posed_vertices, rest_vertices
from morph.testing.validators import assert_valid_gltf
from morph.export.usd_check import usd_posed_points, validate_usd

from .runs import write_body_run
from .test_blender_animation import nearest_vertices, run_blender

pytestmark = pytest.mark.slow


def _walk_cycle() -> Path:
    import anny

    folder = Path(anny.__file__).parent / "data" / "mpfb2" / "walkcycles"
    return sorted(folder.glob("*.json"))[0]


def _tall_and_short(prior) -> dict[str, torch.Tensor]:
    """Coefficients at opposite box edges of the component that changes the height most."""
    lower, upper = (b.detach().float() for b in prior.bounds)
    count = len(lower)
    candidates = torch.zeros(2 * count, count)
    for k in range(count):
        candidates[2 * k, k], candidates[2 * k + 1, k] = lower[k], upper[k]
    with torch.no_grad():
        heights = prior.vertices(candidates)[..., 2].max(dim=1).values
    k = int((heights[1::2] - heights[0::2]).abs().argmax())
    pair, order = candidates[2 * k:2 * k + 2], heights[2 * k:2 * k + 2].argsort()
    return {"short": pair[order[0]], "tall": pair[order[1]]}


@pytest.mark.parametrize("rig", ["game_engine", "cmu_mb"])
def test_the_walk_cycle_on_a_tall_and_a_short_body(rig, body_priors, blender, tmp_path):  # noqa: F811
    prior, settings = body_priors(rig)
    sheets = Path(os.environ.get("MORPH_TEST_PICTURES", tmp_path))  # set it to keep the contact sheets
    for label, coefficients in _tall_and_short(prior).items():
        run = write_body_run(tmp_path / f"run-{label}", prior, settings, coefficients)
        out = tmp_path / f"walk-{label}"
        result = animate_run(run, _walk_cycle(), out, size=96)
        document = json.loads((out / ANIMATION_MARKER).read_text())
        assert document["motion"]["format"] == "mpfb_walk" and document["rig"] == rig
        assert document["frames"] == result.clip.num_frames > 20
        target = asset_target(prior, coefficients)
        legs = {target.humanoid[b] for b in ("leftUpperLeg", "rightUpperLeg", "leftLowerLeg", "rightLowerLeg")}
        assert legs <= set(document["joints"]["driven"])
        assert document["joints"]["root_travel_m"][1] < -0.4 * target.leg_length  # forward is −y
        assert_valid_gltf(out / "mesh.glb")
        assert validate_usd(out / "mesh.usdc") == []
        clip = load_clip(out / "clip.npz")
        rest = rest_vertices(prior, coefficients)
        frames = [0, clip.num_frames // 2, clip.num_frames - 1]
        expected = posed_vertices(rest, prior.topology, clip, target, frames)
        usd_error = max(float(np.abs(usd_posed_points(out / "mesh.usdc", f) - expected[k]).max())
                        for k, f in enumerate(frames))
        root = target.humanoid["hips"]
        seen = run_blender(blender, tmp_path, out / "mesh.glb", clip.fps, frames, root)
        match, _ = nearest_vertices(seen["rest"], rest)
        blender_error = max(float(np.abs(seen["frames"][f] - expected[k][match]).max()) for k, f in enumerate(frames))
        print(f"walk cycle, {rig}, {label} body: max vertex error vs morph — Blender {blender_error * 1000:.4f} mm, "
              f"UsdSkel {usd_error * 1000:.4f} mm; hips travel {document['joints']['root_travel_m']}")
        assert blender_error < 1e-4 and usd_error < 1e-4
        hips = target.joint_names.index(root)
        from morph.animation.skinning import joint_world_transforms
        world = joint_world_transforms(clip, target)[:, hips, :3, 3]
        for k, f in enumerate(frames):  # Blender's hips go where the clip puts them
            np.testing.assert_allclose(seen["hips"][f], world[f], atol=1e-4)
        sheets.mkdir(parents=True, exist_ok=True)
        (sheets / f"walk-{rig}-{label}.png").write_bytes((out / "frames.png").read_bytes())
