"""Meshes made of parts (``topology.tile_names``): one named mesh per part in GLB, USD, OBJ and VRM.

The asset is :mod:`morph.testing.parts`' two-part house: part ``body`` (the house, tiles 1001 and
1002, 9 vertices) and part ``shell`` (walls and roof a little outside it, tile 1003, 9 vertices
of its own), one skeleton, every vertex skinned, both expressions on both parts. The run folder
is written the way ``morph run`` writes one (``write_run_outputs``) and read back with morph's
readers and the validators (Khronos glTF validator, ``pxr.UsdValidation``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pygltflib as gl
import pytest
import torch

from morph.animation.clip import Clip
from morph.errors import InvalidMeshError
from morph.export import mesh_parts, read_usd_meshes, validate_usd, write_glb, write_obj
from morph.io.gltf import read_glb
from morph.io.obj import read_obj
from morph.testing.blender import EVALUATED_POINTS, run_blender_script
from morph.testing.parts import SHELL_VERTICES, HOUSE_VERTICES, TinyPartsPrior, two_part_topology
from morph.testing.tiny_prior import TINY_EXPRESSION_NAMES, TINY_JOINT_NAMES, registered_tiny_prior, write_tiny_run
from morph.testing.validators import assert_valid_gltf

COEFFICIENTS = torch.tensor([0.5, -0.3, 0.2, 0.1])
PARTS = {"body": np.arange(HOUSE_VERTICES), "shell": HOUSE_VERTICES + np.arange(SHELL_VERTICES)}


@pytest.fixture(scope="module")
def parts_run(tmp_path_factory):
    """(run folder, prior, [N, 3] world vertices, [J, 3] joints) of the two-part prior."""
    with registered_tiny_prior(TinyPartsPrior):
        prior = TinyPartsPrior()
        folder = write_tiny_run(tmp_path_factory.mktemp("parts") / "run", COEFFICIENTS, prior=prior)
        verts = prior.vertices(COEFFICIENTS[None])[0].numpy().astype(np.float64)
        joints = prior.joints(COEFFICIENTS[None])[0].numpy().astype(np.float64)
        yield folder, prior, verts, joints


def _nearest(points: np.ndarray, verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the nearest of ``verts`` for every point, its distance)."""
    distance = np.linalg.norm(points[:, None] - verts[None], axis=2)
    return distance.argmin(axis=1), distance.min(axis=1)


def test_the_two_part_topology_splits_into_its_named_parts():
    topology = two_part_topology()
    parts = mesh_parts(topology)
    assert [(p.name, p.tiles, len(p.vertices), len(p.polygons)) for p in parts] == [
        ("body", (1001, 1002), 9, 9), ("shell", (1003,), 9, 8)]
    for part in parts:
        assert np.array_equal(part.vertices, PARTS[part.name])
    assert topology.skin_weights.shape[0] == topology.expression_deltas.shape[1] == topology.num_vertices == 18


def test_the_glb_has_one_named_mesh_and_node_per_part_on_one_shared_skin(parts_run):
    folder, prior, verts, joints = parts_run
    path = folder / "mesh.glb"
    assert_valid_gltf(path)  # Khronos validator: 0 errors
    gltf = gl.GLTF2.load_binary(str(path))
    mesh_nodes = [node for node in gltf.nodes if node.mesh is not None]
    assert [(node.name, gltf.meshes[node.mesh].name) for node in mesh_nodes] == [("body", "body"), ("shell", "shell")]
    assert len(gltf.skins) == 1 and {node.skin for node in mesh_nodes} == {0}  # one skin, one joint hierarchy
    assert [n.name for n in gltf.nodes if n.mesh is None] == list(TINY_JOINT_NAMES)
    assert [m.name for m in gltf.materials] == ["body_1001", "body_1002", "shell"]
    assert all(m.pbrMetallicRoughness.baseColorTexture is not None for m in gltf.materials)
    for mesh in gltf.meshes:  # the same targets on every part: one weight drives them all
        assert mesh.extras["targetNames"] == list(TINY_EXPRESSION_NAMES) and mesh.weights == [0.0, 0.0]

    contents = read_glb(path)
    assert contents.mesh_names == ["body", "shell"] == contents.skinned_meshes
    assert contents.joint_names == list(TINY_JOINT_NAMES)
    np.testing.assert_allclose(contents.joints_world, joints, atol=1e-6)
    deltas = prior.topology.expression_deltas.numpy()
    skin = prior.topology.skin_weights.numpy()
    for name, primitives in contents.parts().items():
        positions = np.concatenate([p.positions_world for p in primitives])
        index, distance = _nearest(positions, verts)
        assert distance.max() < 1e-6
        assert set(index.tolist()) == set(PARTS[name].tolist())  # exactly the part's vertices, no other
        targets = np.concatenate([p.targets for p in primitives], axis=1)
        np.testing.assert_allclose(targets, deltas[:, index], atol=1e-7)
        weights = -np.sort(-np.concatenate([p.weights for p in primitives]), axis=1)  # 3 sets of 4: 12 slots
        np.testing.assert_allclose(weights[:, :9], -np.sort(-skin[index], axis=1), atol=1e-6)
        assert not weights[:, 9:].any()


def test_an_animation_drives_every_parts_morph_targets_and_the_shared_skeleton(parts_run, tmp_path):
    _, prior, verts, joints = parts_run
    frames = 3
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (frames, len(TINY_JOINT_NAMES), 1))
    rotations[:, 6] = [0.0, np.sin(0.3), 0.0, np.cos(0.3)]  # arm_l
    weights = np.linspace(0, 1, frames)[:, None].repeat(2, axis=1)
    clip = Clip(fps=10.0, joint_names=TINY_JOINT_NAMES, rotations=rotations, root_translation=np.zeros((frames, 3)),
                expression_names=TINY_EXPRESSION_NAMES, expression_weights=weights)
    path = write_glb(tmp_path / "animated.glb", verts, prior.topology, joints_world=joints, animation=clip)
    assert_valid_gltf(path)
    gltf = gl.GLTF2.load_binary(str(path))
    (animation,) = gltf.animations
    weight_nodes = [gltf.nodes[c.target.node].name for c in animation.channels if c.target.path == "weights"]
    assert weight_nodes == ["body", "shell"]
    outputs = {animation.samplers[c.sampler].output for c in animation.channels if c.target.path == "weights"}
    assert len(outputs) == 1  # both parts read the same weights


def test_usd_has_one_mesh_prim_per_part_bound_to_one_skeleton(parts_run):
    from pxr import Usd, UsdGeom, UsdShade, UsdSkel

    folder, prior, verts, joints = parts_run
    path = folder / "mesh.usdc"
    assert validate_usd(path) == []
    meshes = read_usd_meshes(path)
    assert list(meshes) == ["body", "shell"]
    topology = prior.topology
    for name, usd in meshes.items():
        np.testing.assert_allclose(usd.points, verts[PARTS[name]], atol=1e-6)
        assert usd.blend_shapes == list(TINY_EXPRESSION_NAMES)
        np.testing.assert_allclose(usd.blend_shape_offsets, topology.expression_deltas.numpy()[:, PARTS[name]],
                                   atol=1e-7)
        np.testing.assert_allclose(usd.rest_skinned_points, usd.points, atol=1e-5)  # bound at this shape
        np.testing.assert_allclose(usd.joint_weights.sum(axis=1), 1.0, atol=1e-6)
        assert usd.joint_names == list(TINY_JOINT_NAMES)
        assert usd.st_indices.max() < len(usd.st) and usd.face_vertex_indices.max() == len(usd.points) - 1
    assert sorted(meshes["body"].subsets) == ["body_1001", "body_1002"] and list(meshes["shell"].subsets) == ["shell"]
    assert meshes["shell"].subset_textures["shell"] == "./textures/albedo.1003.png"
    assert len(meshes["body"].face_vertex_counts) == 9 and len(meshes["shell"].face_vertex_counts) == 8
    np.testing.assert_allclose(meshes["shell"].st.min(axis=0), [2.0, 0.0], atol=0.1)  # tile 1003's own UVs

    stage = Usd.Stage.Open(str(path))
    prims = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert [str(p.GetPath()) for p in prims] == ["/tiny_parts/body", "/tiny_parts/shell"]
    skeletons = {str(UsdSkel.BindingAPI(p).GetInheritedSkeleton().GetPath()) for p in prims}
    assert skeletons == {"/tiny_parts/Skeleton"} and all(UsdSkel.Root.Find(p) for p in prims)
    materials = {str(UsdShade.MaterialBindingAPI(s.GetPrim()).ComputeBoundMaterial()[0].GetPath())
                 for p in prims for s in UsdShade.MaterialBindingAPI(p).GetMaterialBindSubsets()}
    assert materials == {"/tiny_parts/Materials/body_1001", "/tiny_parts/Materials/body_1002",
                         "/tiny_parts/Materials/shell"}


def test_obj_has_one_object_group_and_material_per_part(parts_run):
    folder, prior, verts, _ = parts_run
    mesh = read_obj(folder / "mesh.obj")
    assert {name: list(indices) for name, indices in mesh.groups.items()} == {
        name: list(indices) for name, indices in PARTS.items()}
    np.testing.assert_allclose(mesh.world_vertices(), verts, atol=1e-6)  # vertex numbering is the topology's
    assert sorted(set(zip(mesh.polygon_objects, mesh.polygon_materials))) == [
        ("body", "body_1001"), ("body", "body_1002"), ("shell", "shell")]
    text = (folder / "mesh.obj").read_text()
    assert text.count("\no ") == 2 and "o body\ng body\n" in text and "o shell\ng shell\nusemtl shell\n" in text
    mtl = (folder / "mesh.mtl").read_text()
    assert [line.split()[1] for line in mtl.splitlines() if line.startswith("newmtl")] == [
        "body_1001", "body_1002", "shell"]
    assert "map_Kd textures/albedo.1003.png" in mtl


def test_a_part_without_polygons_is_skipped_and_bad_part_maps_are_refused(tmp_path):
    topology = two_part_topology()
    verts = torch.zeros(topology.num_vertices, 3) + torch.arange(topology.num_vertices)[:, None] * 0.01
    extra = dataclasses.replace(topology, tile_names={**topology.tile_names, 1005: "hat"})
    gltf = gl.GLTF2.load_binary(str(write_glb(tmp_path / "a.glb", verts, extra)))
    assert [m.name for m in gltf.meshes] == ["body", "shell"]
    unnamed = dataclasses.replace(topology, tile_names={1001: "body", 1003: "shell"})
    with pytest.raises(InvalidMeshError, match=r"UDIM tiles \[1002\] hold polygons but tile_names"):
        write_glb(tmp_path / "b.glb", verts, unnamed)
    shared = dataclasses.replace(topology, tile_names={1001: "body", 1002: "roof", 1003: "shell"})
    with pytest.raises(InvalidMeshError, match=r"used by both part 'body' and part 'roof'"):
        write_obj(tmp_path / "c.obj", verts, shared)
    assert not (tmp_path / "b.glb").exists() and not (tmp_path / "c.obj").exists()


# -- VRM and Blender (slow: Chromium and Blender start in seconds) -------------------------------------

def _humanoid_with_hat():
    """The VRM tests' stick humanoid with a second part, a ``hat``: a copy of the head's quad 1 cm in
    front of it (tile 1002), skinned to the head and moved by the head's expressions."""
    from tests.export.test_vrm import StickHumanoid, _stick_model

    model = _stick_model()
    topology, mean = model.topology, model.mean
    head = list(StickHumanoid.humanoid_bones).index("head")
    quad = torch.arange(4 * head, 4 * head + 4)
    n, count = topology.num_vertices, len(topology.uvs)
    polygon = torch.nonzero(topology.triangle_polygon == head)[:, 0]
    hat = dataclasses.replace(
        topology,
        triangles=torch.cat([topology.triangles, topology.triangles[polygon] - 4 * head + n]),
        polygon_sizes=torch.cat([topology.polygon_sizes, torch.tensor([4])]),
        polygon_vertices=torch.cat([topology.polygon_vertices, torch.arange(n, n + 4)]),
        uvs=torch.cat([topology.uvs, topology.uvs[quad] + torch.tensor([1.0, 0.0])]),
        polygon_uvs=torch.cat([topology.polygon_uvs, torch.arange(count, count + 4)]),
        triangle_uvs=torch.cat([topology.triangle_uvs, topology.triangle_uvs[polygon] - 4 * head + count]),
        triangle_polygon=torch.cat([topology.triangle_polygon,
                                    torch.full((len(polygon),), len(topology.polygon_sizes))]),
        num_vertices=n + 4, skin_joints=torch.cat([topology.skin_joints, topology.skin_joints[quad]]),
        skin_weights=torch.cat([topology.skin_weights, topology.skin_weights[quad]]),
        expression_deltas=torch.cat([topology.expression_deltas, topology.expression_deltas[:, quad]], dim=1),
        tile_names={1001: "body", 1002: "hat"})
    verts = torch.cat([mean, mean[quad] - torch.tensor([0.0, 0.01, 0.0])])
    return hat, verts, model.joint_mean, StickHumanoid.humanoid_bones


_VRM_PAGE = r"""<!doctype html><html><head>
""" + "{IMPORT_MAP}" + r"""
</head><body><pre id="out">pending</pre><script type="module">
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
import { VRMLoaderPlugin } from "@pixiv/three-vrm";
const out = document.getElementById("out");
try {
  const loader = new GLTFLoader();
  loader.register((parser) => new VRMLoaderPlugin(parser));
  const gltf = await loader.loadAsync("/hat.vrm");
  const vrm = gltf.userData.vrm;
  const meshes = [];
  vrm.scene.traverse((o) => { if (o.isSkinnedMesh) meshes.push(o); });
  vrm.expressionManager.setValue("aa", 1.0);
  vrm.expressionManager.update();
  const jaw = Object.fromEntries(meshes.map((m) => [m.name,
    m.morphTargetInfluences[m.morphTargetDictionary["jawOpen"]]]));
  out.textContent = "RESULT " + JSON.stringify({
    names: meshes.map((m) => m.name).sort(),
    skeletons: new Set(meshes.map((m) => m.skeleton.bones[0].uuid)).size,
    head: vrm.humanoid.getRawBoneNode("head").name, jaw});
} catch (error) { out.textContent = "ERROR " + error; }
</script></body></html>
"""


@pytest.mark.slow
def test_a_vrm_of_a_mesh_made_of_parts_keeps_every_part_and_three_vrm_loads_it(tmp_path):
    from morph.export.vrm import vrm_meta, write_vrm
    from tests.export.three_vrm import IMPORT_MAP, run_page

    topology, verts, joints, bones = _humanoid_with_hat()
    path = write_vrm(tmp_path / "hat.vrm", verts, topology, None, joints, bones, vrm_meta("hat", "CC0 1.0"))
    assert_valid_gltf(path)
    gltf = gl.GLTF2.load_binary(str(path))
    nodes = {n.name: i for i, n in enumerate(gltf.nodes) if n.mesh is not None}
    assert list(nodes) == ["body", "hat"] and {gltf.nodes[i].skin for i in nodes.values()} == {0}
    binds = gltf.extensions["VRMC_vrm"]["expressions"]["preset"]["aa"]["morphTargetBinds"]
    assert sorted(b["node"] for b in binds) == sorted(nodes.values())  # jawOpen bound on both parts
    seen = run_page(tmp_path / "site", {"hat.vrm": path}, _VRM_PAGE.replace("{IMPORT_MAP}", IMPORT_MAP))
    assert seen["names"] == ["body", "hat"] and seen["skeletons"] == 1 and seen["head"] == "j_head"
    assert seen["jaw"] == {"body": pytest.approx(0.9), "hat": pytest.approx(0.9)}


_BLENDER_SCRIPT = r"""
import bpy, json, sys
arguments = json.loads(sys.argv[sys.argv.index("--") + 1])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_scene.gltf(filepath=arguments["path"])
armatures = [o for o in bpy.data.objects if o.type == "ARMATURE"]
meshes = [o for o in bpy.data.objects if o.type == "MESH"]
""" + EVALUATED_POINTS + r"""
before = points(meshes)
bone = armatures[0].pose.bones["arm_l"]
bone.rotation_mode = "XYZ"
bone.rotation_euler = (0.0, 0.0, 0.8)
bpy.context.view_layer.update()
after = points(meshes)
print("RESULT " + json.dumps({
    "armatures": len(armatures), "meshes": sorted(o.name for o in meshes),
    "parents": {o.name: o.parent.name if o.parent else None for o in meshes},
    "deformers": {o.name: [m.object.name for m in o.modifiers if m.type == "ARMATURE" and m.object] for o in meshes},
    "vertices": {name: len(p) for name, p in before.items()},
    "moved": {name: max(max(abs(a - b) for a, b in zip(p, q)) for p, q in zip(before[name], after[name]))
              for name in before}}))
"""


@pytest.mark.slow
def test_blender_imports_one_object_per_part_on_one_armature_and_a_bone_moves_both(parts_run, tmp_path, blender):
    folder = parts_run[0]
    seen = run_blender_script(blender, tmp_path / "inspect.py", _BLENDER_SCRIPT, {"path": str(folder / "mesh.glb")})
    assert seen["armatures"] == 1 and seen["meshes"] == ["body", "shell"]
    (armature,) = set(seen["parents"].values())
    assert armature is not None and all(d == [armature] for d in seen["deformers"].values())
    assert seen["vertices"]["body"] >= HOUSE_VERTICES and seen["vertices"]["shell"] >= SHELL_VERTICES
    # arm_l (0.5 on the walls' top corners, copied to the shell's) turned 0.8 rad about its head: mm on a 20 cm house
    assert seen["moved"]["body"] > 0.002 and seen["moved"]["shell"] > 0.002
