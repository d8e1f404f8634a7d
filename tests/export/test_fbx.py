"""``morph export --format fbx``: Blender and Assimp read back the skeleton, weights, shape keys, texture and take.

Each FBX is compared with the GLB it was made from, both read the same way: Blender (Debian's
``blender``; its FBX importer turns the file's centimetres back into metres) gives the bone count,
every vertex's weights, the shape-key names and values, the material's image and the hip bone's
world position per frame; the Open Asset Import Library (Debian's ``assimp-utils``, a reader
that shares no code with Blender) gives the bone, mesh and animation counts. Without Blender or
``assimp`` the tests skip, saying so (``MORPH_REQUIRE_BLENDER=1`` makes that a failure, as in CI).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from morph.testing.tiny_prior import TinyPrior
from morph.testing.usd import write_prior_run
from tests.animation.conftest import animation_cache_dir, body_priors  # noqa: F401 - fixtures
from tests.animation.runs import write_body_run

pytestmark = pytest.mark.slow  # Blender starts in a few seconds; the walk runs on the 13,718-vertex body

_INSPECT = r"""
import bpy, json, sys
args = json.loads(sys.argv[sys.argv.index("--") + 1])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
if args["fps"]:
    scene.render.fps, scene.render.fps_base = round(args["fps"]), round(args["fps"]) / args["fps"]
if args["path"].endswith(".fbx"):
    bpy.ops.import_scene.fbx(filepath=args["path"], anim_offset=0.0)  # frame k of the take at frame k, as the GLB
else:
    bpy.ops.import_scene.gltf(filepath=args["path"])
mesh = next(o for o in bpy.data.objects if o.type == "MESH")
armature = next((o for o in bpy.data.objects if o.type == "ARMATURE"), None)
world = mesh.matrix_world
names = {g.index: g.name for g in mesh.vertex_groups}
blocks = mesh.data.shape_keys.key_blocks if mesh.data.shape_keys else []
basis = [world @ p.co for p in blocks[0].data] if blocks else []
images = sorted({n.image.name for m in mesh.data.materials if m and m.use_nodes for n in m.node_tree.nodes
                 if n.type == "TEX_IMAGE" and n.image is not None and n.image.size[0] > 0})
hips = []
if args["root"] and armature is not None:
    for frame in range(args["frames"]):
        scene.frame_set(frame)
        hips.append(list(armature.matrix_world @ armature.pose.bones[args["root"]].head))
print("RESULT " + json.dumps({
    "bones": sorted(b.name for b in armature.data.bones) if armature else [],
    "verts": [list(world @ v.co) for v in mesh.data.vertices],
    "weights": [{names[g.group]: g.weight for g in v.groups if g.weight > 0} for v in mesh.data.vertices],
    "keys": {k.name: k.value for k in blocks[1:]},
    "key_offsets": {k.name: max(((world @ p.co) - q).length for p, q in zip(k.data, basis)) for k in blocks[1:]},
    "images": images, "hips": hips,
    "actions": [a.name for a in bpy.data.actions]}))
"""


def _morph(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "morph_cli", *args], capture_output=True, text=True, timeout=600,
                          env={**os.environ, "MORPH_SKIP_HOOK_COMMANDS": "1", **(env or {})})


def _assimp() -> str:
    path = shutil.which("assimp")
    if path is None:
        message = "the Open Asset Import Library's assimp is not installed (Debian: apt-get install assimp-utils)"
        if os.environ.get("MORPH_REQUIRE_BLENDER") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return path


def _inspect(blender: str, tmp_path: Path, path: Path, fps: float | None = None, root: str = "",
             frames: int = 0) -> dict:
    script = tmp_path / "inspect_fbx.py"
    script.write_text(_INSPECT)
    arguments = json.dumps({"path": str(path), "fps": fps, "root": root, "frames": frames})
    result = subprocess.run([blender, "-b", "--factory-startup", "--python", str(script), "--", arguments],
                            capture_output=True, text=True, timeout=600)
    line = next((x for x in result.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, result.stdout[-3000:] + result.stderr[-3000:]
    seen = json.loads(line[len("RESULT "):])
    seen["verts"], seen["hips"] = np.array(seen["verts"]), np.array(seen["hips"])
    return seen


def _assimp_counts(assimp: str, path: Path) -> dict[str, int]:
    """Bones, meshes and animations as ``assimp info`` reads them.

    ``Bones`` is the skeleton: the nodes of the node hierarchy's largest subtree that holds no mesh,
    less the FBX's ``Armature`` node above the root bone (Blender's armature object, which Unreal
    leaves out). The header's own bone count is not used: it counts skin clusters with weights,
    which leaves out a weightless root bone in FBX but not in glTF, whose skin lists every joint.
    """
    out = subprocess.run([assimp, "info", str(path)], capture_output=True, text=True, timeout=300).stdout
    header = {key: re.search(rf"^{key}:\s+(\d+)", out, re.M) for key in ("Meshes", "Animations")}
    assert all(header.values()) and "Node hierarchy:" in out, out[-2000:]
    nodes: list[tuple[int, str]] = []  # (depth, text) in tree order
    for line in out.split("Node hierarchy:", 1)[1].splitlines():
        match = re.match(r"^([│ ]*)[├└]╴(.+)$", line)
        if match:
            nodes.append((len(match.group(1)) // 2 + 1, match.group(2)))
        elif line.strip() and not nodes:
            nodes.append((0, line.strip()))
    sizes, has_mesh = [1] * len(nodes), ["(mesh" in text for _, text in nodes]
    stack: list[int] = []
    for index in range(len(nodes) - 1, -1, -1):  # children follow their parent: fold them in from the end
        depth = nodes[index][0]
        while stack and nodes[stack[-1]][0] > depth:
            child = stack.pop()
            if nodes[child][0] == depth + 1:
                sizes[index] += sizes[child]
                has_mesh[index] |= has_mesh[child]
        stack.append(index)
    skeleton = max((i for i in range(len(nodes)) if not has_mesh[i]), key=lambda i: sizes[i])
    bones = sizes[skeleton] - (nodes[skeleton][1] == "Armature")
    return {"Bones": bones, **{key: int(match.group(1)) for key, match in header.items()}}


def _compare(fbx: dict, glb: dict) -> float:
    """Assert the FBX's mesh is the GLB's (vertex for vertex, weights, shape keys, an image); the largest weight gap."""
    assert fbx["bones"] == glb["bones"] and len(glb["bones"]) > 1
    assert fbx["verts"].shape == glb["verts"].shape
    assert np.abs(fbx["verts"] - glb["verts"]).max() < 1e-5  # same order, metres again
    worst = 0.0
    for ours, theirs in zip(fbx["weights"], glb["weights"]):
        groups = set(ours) | set(theirs)
        worst = max(worst, max(abs(ours.get(g, 0.0) - theirs.get(g, 0.0)) for g in groups))
    assert worst < 1e-4
    assert list(fbx["keys"]) == list(glb["keys"]) and len(glb["keys"]) > 0
    for name, value in glb["keys"].items():
        assert fbx["keys"][name] == pytest.approx(value, abs=1e-6)
        assert fbx["key_offsets"][name] == pytest.approx(glb["key_offsets"][name], abs=1e-5)
    # the albedo travels; the ORM texture reaches Blender's BSDF through Separate Color nodes, which
    # Blender's FBX exporter does not follow (docs/guides/fbx.md)
    albedo = [name for name in glb["images"] if name.startswith("albedo.")]
    assert sorted(fbx["images"]) == sorted(albedo) and albedo
    return worst


def test_a_run_exports_an_fbx_that_blender_and_assimp_read_as_the_glb(blender, tmp_path):
    assimp = _assimp()
    folder = write_prior_run(tmp_path / "run", TinyPrior(), "tiny", torch.tensor([0.5, -0.3, 0.2, 0.1]),
                             shape_keys=3)
    start = time.perf_counter()
    result = _morph("export", str(folder), "--format", "fbx")
    seconds = time.perf_counter() - start
    assert result.returncode == 0, result.stdout + result.stderr
    fbx = tmp_path / "run.fbx"  # beside the folder: the run folder's own files are unchanged
    assert fbx.is_file() and "wrote" in result.stdout
    seen, expected = _inspect(blender, tmp_path, fbx), _inspect(blender, tmp_path, folder / "mesh.glb")
    worst = _compare(seen, expected)
    assert seen["actions"] == []  # a still asset has no take
    counts = _assimp_counts(assimp, fbx)
    assert counts == _assimp_counts(assimp, folder / "mesh.glb") == {"Bones": len(seen["bones"]), "Meshes": 2,
                                                                    "Animations": 0}  # a mesh per UDIM tile
    print(f"FBX of the tiny run: {len(seen['bones'])} bones, max weight difference {worst:.2e}, "
          f"assimp {counts}, export {seconds:.1f} s")
    again = _morph("export", str(folder), "--format", "fbx")
    assert again.returncode == 1 and "--overwrite" in again.stderr  # an existing file is kept …
    assert _morph("export", str(folder), "-f", "fbx", "--overwrite").returncode == 0  # … or replaced


def test_a_runs_level_of_detail_exports_as_an_fbx_of_its_own(blender, tmp_path):
    from morph.testing.tiny_layers import registered_tiny_layers
    from tests.run.test_lods import _write

    with registered_tiny_layers(tmp_path / "assets", proxies=True):
        _write(tmp_path / "run", lods=("house5",))
    result = _morph("export", str(tmp_path / "run"), "--format", "fbx", "--lod", "house5")
    assert result.returncode == 0, result.stdout + result.stderr
    fbx = tmp_path / "run.house5.fbx"  # beside the folder, named after the LOD
    seen = _inspect(blender, tmp_path, fbx)
    expected = _inspect(blender, tmp_path, tmp_path / "run" / "lods" / "house5.glb")
    _compare(seen, expected)
    # the proxy (5 vertices, split at its 16 UV corners as Blender splits a GLB's), with its expressions
    assert len(seen["verts"]) == len(expected["verts"]) == 16 and set(seen["keys"]) == {"jawOpen", "roofUp"}
    assert seen["bones"] == _inspect(blender, tmp_path, tmp_path / "run" / "mesh.glb")["bones"]  # the same skeleton
    unknown = _morph("export", str(tmp_path / "run"), "--format", "fbx", "--lod", "proxy741")
    assert unknown.returncode == 1 and "its LODs: house5" in unknown.stderr


def test_a_missing_blender_is_one_line_saying_how_to_get_it(tmp_path):
    import importlib.util

    if importlib.util.find_spec("bpy") is not None:
        pytest.skip("the bpy module is installed, so Blender is never missing here")
    folder = write_prior_run(tmp_path / "run", TinyPrior(), "tiny", torch.tensor([0.5, -0.3, 0.2, 0.1]))
    result = _morph("export", str(folder), "--format", "fbx",
                    env={"PATH": str(tmp_path / "empty"), "MORPH_BLENDER": ""})
    assert result.returncode == 1
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    assert "needs Blender" in lines[0] and "apt-get install blender" in lines[0] and "MORPH_BLENDER" in lines[0]
    assert not (tmp_path / "run.fbx").exists()


def test_the_walk_plays_in_blender_from_the_fbx_as_from_the_glb(blender, body_priors, tmp_path,  # noqa: F811
                                                                monkeypatch):
    import anny

    from morph.animation.animate import animate_run, load_clip
    from morph.animation.asset import asset_target
    from morph.run.fbx import export_fbx

    assimp = _assimp()
    prior, settings = body_priors("anny")
    monkeypatch.setenv("MORPH_CACHE_DIR", os.environ.get("MORPH_CACHE_DIR") or str(tmp_path / "cache"))
    coefficients = 0.6 * prior.bounds[1].detach().float()
    run = write_body_run(tmp_path / "run", prior, settings, coefficients)
    walk = sorted((Path(anny.__file__).parent / "data" / "mpfb2" / "walkcycles").glob("*.json"))[0]
    animate_run(run, walk, tmp_path / "walk", size=32)
    clip = load_clip(tmp_path / "walk" / "clip.npz")
    start = time.perf_counter()
    result = export_fbx(tmp_path / "walk", tmp_path / "walk.fbx")
    seconds = time.perf_counter() - start
    assert result.take == walk.stem and result.fps == clip.fps
    root = asset_target(prior, coefficients).humanoid["hips"]
    seen = _inspect(blender, tmp_path, result.path, clip.fps, root, clip.num_frames)
    expected = _inspect(blender, tmp_path, tmp_path / "walk" / "mesh.glb", clip.fps, root, clip.num_frames)
    worst = _compare(seen, expected)
    assert any(walk.stem in name for name in seen["actions"])  # the take, named after the clip
    travel = {k: float(np.linalg.norm(s["hips"][-1] - s["hips"][0])) for k, s in (("fbx", seen), ("glb", expected))}
    gap = float(np.linalg.norm(seen["hips"] - expected["hips"], axis=1).max())
    print(f"FBX of the walk: {len(seen['bones'])} bones, max weight difference {worst:.2e}, hip travel "
          f"{travel['fbx']:.4f} m (GLB {travel['glb']:.4f} m), largest hip gap over {clip.num_frames} frames "
          f"{gap * 1000:.4f} mm (travel differs by {abs(travel['fbx'] - travel['glb']) * 1000:.4f} mm), "
          f"export {seconds:.1f} s")
    assert travel["glb"] > 0.3  # the hips walk
    assert abs(travel["fbx"] - travel["glb"]) < 0.01 and gap < 0.01
    counts = _assimp_counts(assimp, result.path)
    assert counts == _assimp_counts(assimp, tmp_path / "walk" / "mesh.glb")
    assert counts["Bones"] == len(seen["bones"]) and counts["Animations"] == 1
    print(f"assimp reads the walk's FBX and GLB alike: {counts}")
