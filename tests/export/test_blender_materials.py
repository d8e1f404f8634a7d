"""Blender 3.4 imports the material channels: roughness, metalness and occlusion wired as glTF and MTL say.

Blender's glTF importer splits the ORM image with a Separate Color node (G -> Principled BSDF
Roughness, B -> Metallic) and puts R into the "Occlusion" input of its "glTF Material Output"
group node (Cycles and Eevee do not render occlusion; the group keeps it for re-export); the
image is Non-Color. Its OBJ importer links ``map_Pr``/``map_Pm`` to Roughness/Metallic (it
has no occlusion slot). Runs Blender headless when it is on PATH, else skips.
"""

from __future__ import annotations

import json
import subprocess

import pytest

from morph.export.blender import blender_environment
from morph.testing.tiny_prior import registered_tiny_prior, write_tiny_run

pytestmark = pytest.mark.slow  # Blender starts in a few seconds

_SCRIPT = r"""
import bpy, json, sys
path = sys.argv[sys.argv.index("--") + 1]
bpy.ops.wm.read_factory_settings(use_empty=True)
if path.endswith(".glb"):
    bpy.ops.import_scene.gltf(filepath=path)
else:
    bpy.ops.wm.obj_import(filepath=path)
seen = {}
for material in bpy.data.materials:
    links = []
    for link in material.node_tree.links:
        source = link.from_node
        image = source.image if source.type == "TEX_IMAGE" else None
        if source.type == "SEPARATE_COLOR":  # follow the channel split back to its image
            source = source.inputs[0].links[0].from_node
            image = source.image
        target = link.to_node.node_tree.name if link.to_node.type == "GROUP" else link.to_node.type
        links.append({"image": image.name if image else None, "colorspace": image.colorspace_settings.name if image else None,
                      "output": link.from_socket.name, "to": target, "socket": link.to_socket.name})
    seen[material.name] = links
print("RESULT " + json.dumps(seen))
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    with registered_tiny_prior():
        return write_tiny_run(tmp_path_factory.mktemp("run") / "run")


def _import(blender: str, path, tmp_path) -> dict:
    script = tmp_path / "inspect.py"
    script.write_text(_SCRIPT)
    result = subprocess.run([blender, "-b", "--factory-startup", "--python", str(script), "--", str(path)],
                            capture_output=True, text=True, timeout=300, env=blender_environment())
    line = next((x for x in result.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, result.stdout[-2000:] + result.stderr[-2000:]
    return json.loads(line[len("RESULT "):])


def _link(links: list[dict], socket: str, to: str) -> dict:
    found = [link for link in links if link["socket"] == socket and link["to"] == to]
    assert len(found) == 1, links
    return found[0]


def test_blender_wires_the_glb_orm_into_roughness_metallic_and_occlusion(folder, blender, tmp_path):
    seen = _import(blender, folder / "mesh.glb", tmp_path)
    assert sorted(seen) == ["udim_1001", "udim_1002"]
    for material, links in seen.items():
        tile = material[5:]
        roughness = _link(links, "Roughness", "BSDF_PRINCIPLED")
        metallic = _link(links, "Metallic", "BSDF_PRINCIPLED")
        occlusion = _link(links, "Occlusion", "glTF Material Output")
        for link, channel in ((occlusion, "Red"), (roughness, "Green"), (metallic, "Blue")):
            assert link["output"] == channel and link["image"] == f"orm.{tile}"
            assert link["colorspace"] == "Non-Color"  # linear data, as glTF says
        assert _link(links, "Base Color", "BSDF_PRINCIPLED")["colorspace"] == "sRGB"


def test_blender_links_the_mtl_roughness_and_metalness_maps(folder, blender, tmp_path):
    seen = _import(blender, folder / "mesh.obj", tmp_path)
    assert sorted(seen) == ["udim_1001", "udim_1002"]
    for material, links in seen.items():
        tile = material[5:]
        assert _link(links, "Roughness", "BSDF_PRINCIPLED")["image"] == f"roughness.{tile}.png"
        assert _link(links, "Metallic", "BSDF_PRINCIPLED")["image"] == f"metalness.{tile}.png"
