"""VRM 1.0 avatar export: morph's GLB plus the ``VRMC_vrm`` extension (humanoid, expressions, meta).

A ``.vrm`` file is a GLB whose ``extensions.VRMC_vrm`` says which nodes are the humanoid's bones,
which morph-target mixtures are the standard expressions, and under which terms the avatar may be
used. VRM apps (VTuber tools, VRChat converters, three-vrm, UniVRM) read it; everything else in
the file is :func:`~morph.export.glb.write_glb`'s GLB unchanged (glTF frame: y-up, the front
toward +z, which is also VRM 1.0's required facing).

* **Humanoid.** ``humanoid_bones`` (VRM 1.0 bone name -> joint name, the prior's
  humanoid map) becomes ``humanoid.humanBones[bone].node``. VRM needs the 15 bones of
  :data:`VRM_REQUIRED_BONES`; a map without one of them is refused. morph's joint nodes carry
  translations only (identity rotation and scale), as VRM 1.0 asks of the rest pose. VRM 1.0
  requires that rest to be a T-pose (the specification's ``tpose.md``): a run exported with
  ``export.rest_pose=T`` gives one (:mod:`morph.animation.rest_pose`); with the default A the
  avatar loads and plays, but VRM apps take its A pose for their T, so VRM motion holds its arms
  47° lower than the motion means.
* **Expressions.** The 18 presets (visemes ``aa ih ou ee oh``, ``blink``, ``blinkLeft``,
  ``blinkRight``, emotions ``happy angry sad relaxed surprised``, ``lookUp/Down/Left/Right``,
  ``neutral``) as morph-target binds on the mesh node, mixed from ARKit's shapes by
  :data:`EXPRESSION_PRESETS` (an asset named in ICT FaceKit's way through
  :func:`morph.rigs.arkit.arkit_sources`). A preset whose shapes the asset lacks keeps only
  the binds it can have; ``neutral`` binds nothing (the rest face). VRM's ``Left`` is the
  avatar's left, like ARKit's: ``blinkLeft`` = ``eyeBlinkLeft``, ``lookLeft`` turns both eyes
  toward the avatar's left (left eye out, right eye in).
* **Parts.** A topology made of parts (a dressed body, :mod:`.parts`) keeps the GLB's one mesh
  node per part, all on the one skin, so the layers come along; every expression binds the same
  targets on every part's node.
* **Meta.** ``name``, ``authors``, ``licenseUrl`` (the VRM Public License 1.0 URL the
  specification requires), the usage permissions (``avatarPermission`` etc., permissive
  defaults that the caller overrides), and ``thirdPartyLicenses``: the licences of the data the
  prior was built from (MakeHuman CC0 for ``body``, ICT FaceKit MIT for ``ictface``), which apply
  to every avatar made from it.

Written by hand on top of pygltflib: no installed library writes VRM 1.0.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import pygltflib as gl

from ..rigs.humanoid import HUMANOID_BONES, REQUIRED_HUMANOID_BONES, unknown_bone_problem
from ..atomic import atomic_path
from ..errors import ExportError
from ..types import MeshTopology

__all__ = ["VRM_HUMAN_BONES", "VRM_REQUIRED_BONES", "EXPRESSION_PRESETS", "VRM_LICENSE_URL", "vrm_expressions",
           "vrm_meta", "write_vrm"]

VRM_LICENSE_URL = "https://vrm.dev/licenses/1.0/"

#: VRM 1.0's humanoid bones (``VRMC_vrm.humanoid.humanBones`` keys) and the ones it requires:
#: the humanoid map's own tables (:mod:`morph.rigs.humanoid`), which are VRM's names
VRM_HUMAN_BONES: tuple[str, ...] = HUMANOID_BONES
VRM_REQUIRED_BONES: tuple[str, ...] = REQUIRED_HUMANOID_BONES

#: VRM preset -> ARKit shape -> bind weight. Visemes after the usual ARKit-to-viseme mixes
#: (jaw opening plus lip shape), emotions as the FACS-like mixes ARKit's shapes are made of.
EXPRESSION_PRESETS: dict[str, dict[str, float]] = {
    "aa": {"jawOpen": 0.9},
    "ih": {"jawOpen": 0.2, "mouthStretchLeft": 0.5, "mouthStretchRight": 0.5},
    "ou": {"jawOpen": 0.2, "mouthPucker": 1.0},
    "ee": {"jawOpen": 0.1, "mouthSmileLeft": 0.4, "mouthSmileRight": 0.4, "mouthStretchLeft": 0.4,
           "mouthStretchRight": 0.4},
    "oh": {"jawOpen": 0.5, "mouthFunnel": 0.8},
    "blink": {"eyeBlinkLeft": 1.0, "eyeBlinkRight": 1.0},
    "blinkLeft": {"eyeBlinkLeft": 1.0},
    "blinkRight": {"eyeBlinkRight": 1.0},
    "happy": {"mouthSmileLeft": 1.0, "mouthSmileRight": 1.0, "cheekSquintLeft": 0.5, "cheekSquintRight": 0.5,
              "eyeSquintLeft": 0.4, "eyeSquintRight": 0.4},
    "angry": {"browDownLeft": 1.0, "browDownRight": 1.0, "mouthFrownLeft": 0.6, "mouthFrownRight": 0.6,
              "noseSneerLeft": 0.4, "noseSneerRight": 0.4, "eyeSquintLeft": 0.3, "eyeSquintRight": 0.3},
    "sad": {"browInnerUp": 1.0, "mouthFrownLeft": 0.8, "mouthFrownRight": 0.8, "mouthShrugLower": 0.3},
    "relaxed": {"mouthSmileLeft": 0.4, "mouthSmileRight": 0.4, "eyeSquintLeft": 0.3, "eyeSquintRight": 0.3},
    "surprised": {"eyeWideLeft": 1.0, "eyeWideRight": 1.0, "browInnerUp": 1.0, "browOuterUpLeft": 1.0,
                  "browOuterUpRight": 1.0, "jawOpen": 0.4},
    "lookUp": {"eyeLookUpLeft": 1.0, "eyeLookUpRight": 1.0},
    "lookDown": {"eyeLookDownLeft": 1.0, "eyeLookDownRight": 1.0},
    "lookLeft": {"eyeLookOutLeft": 1.0, "eyeLookInRight": 1.0},
    "lookRight": {"eyeLookInLeft": 1.0, "eyeLookOutRight": 1.0},
    "neutral": {},
}
_EMOTIONS = ("happy", "angry", "sad", "relaxed", "surprised")


def vrm_expressions(target_names: list[str], node: int | Sequence[int]) -> dict:
    """``VRMC_vrm.expressions``: every preset of :data:`EXPRESSION_PRESETS` as binds on ``node``.

    ``target_names``: the mesh's morph-target names in target order (``mesh.extras.targetNames``);
    ``node``: the mesh node, or the nodes of a mesh made of parts (every part has the same targets:
    each bind is repeated on every part's node, so an expression moves the layers with the face).
    """
    from ..rigs.arkit import arkit_sources

    nodes = [node] if isinstance(node, int) else list(node)

    index = {name: i for i, name in enumerate(target_names)}
    presets = {}
    for preset, mix in EXPRESSION_PRESETS.items():
        binds = []
        for arkit, weight in mix.items():
            for source in arkit_sources(arkit, target_names):
                binds += [{"node": n, "index": index[source], "weight": weight} for n in nodes]
        expression: dict[str, Any] = {"morphTargetBinds": binds, "isBinary": False}
        if preset in _EMOTIONS:
            # an emotion already sets the eyelids and the mouth: blinks and visemes blend on top
            expression.update(overrideBlink="blend", overrideMouth="blend", overrideLookAt="none")
        else:
            expression.update(overrideBlink="none", overrideMouth="none", overrideLookAt="none")
        presets[preset] = expression
    return {"preset": presets}


def vrm_meta(name: str, third_party_licenses: str, authors: list[str] | None = None, version: str = "",
             **permissions: Any) -> dict:
    """``VRMC_vrm.meta`` (permissions: ``avatarPermission``, ``commercialUsage``, … override the defaults)."""
    meta = {
        "name": name, "authors": authors or ["morph"], "licenseUrl": VRM_LICENSE_URL,
        "thirdPartyLicenses": third_party_licenses, "avatarPermission": "everyone",
        "allowExcessivelyViolentUsage": False, "allowExcessivelySexualUsage": False,
        "commercialUsage": "corporation", "allowPoliticalOrReligiousUsage": False,
        "allowAntisocialOrHateUsage": False, "creditNotation": "unnecessary", "allowRedistribution": True,
        "modification": "allowModificationRedistribution",
    }
    if version:
        meta["version"] = version
    meta.update(permissions)
    return meta


def _check_humanoid(humanoid_bones: Mapping[str, str], topology: MeshTopology) -> None:
    unknown = sorted(set(humanoid_bones) - set(VRM_HUMAN_BONES))
    respelled = [unknown_bone_problem(bone, VRM_HUMAN_BONES) for bone in unknown
                 if bone.lower() in {name.lower() for name in VRM_HUMAN_BONES}]
    if respelled:
        raise ExportError("; ".join(respelled))
    if unknown:
        raise ExportError(f"humanoid bones {unknown} are not VRM 1.0 bone names; use "
                         f"{', '.join(VRM_HUMAN_BONES[:6])}, … (morph.export.vrm.VRM_HUMAN_BONES)")
    absent = sorted(joint for joint in humanoid_bones.values() if joint not in topology.joint_names)
    if absent:
        raise ExportError(f"the humanoid map names joints {absent} that the skeleton does not have; "
                         f"map onto topology.joint_names")
    missing = [bone for bone in VRM_REQUIRED_BONES if bone not in humanoid_bones]
    if missing:
        raise ExportError(f"the humanoid map lacks VRM's required bones {missing}; a VRM avatar needs all of "
                         f"{', '.join(VRM_REQUIRED_BONES)}")


def write_vrm(path: str | Path, verts_world: Any, topology: MeshTopology, textures: Mapping[int, Any] | None,
              joints_world: Any, humanoid_bones: Mapping[str, str], meta: Mapping[str, Any],
              name: str = "morph", shape_keys: Mapping[str, Any] | None = None) -> Path:
    """Write one shape of a rigged humanoid prior as a VRM 1.0 file, atomically (see the module doc).

    Args:
        verts_world, topology, textures, joints_world, name, shape_keys: as for
            :func:`~morph.export.glb.write_glb` (the skin is required).
        humanoid_bones: VRM bone name -> joint name of ``topology.joint_names``.
        meta: ``VRMC_vrm.meta`` (:func:`vrm_meta`).
    """
    from .glb import write_glb

    if not topology.is_rigged or joints_world is None:
        raise ExportError("VRM needs a skinned humanoid: this topology has no skeleton (or no joint positions were "
                         "given); export a rigged prior such as body")
    _check_humanoid(humanoid_bones, topology)
    path = Path(path)
    with atomic_path(path) as tmp:
        write_glb(tmp, verts_world, topology, textures, joints_world, name=name, shape_keys=shape_keys)
        gltf = gl.GLTF2.load_binary(str(tmp))
        mesh_nodes = [i for i, node in enumerate(gltf.nodes) if node.mesh is not None]  # one per part
        skin_joints = gltf.skins[gltf.nodes[mesh_nodes[0]].skin].joints
        node_of = {gltf.nodes[n].name: n for n in skin_joints}
        mesh = gltf.meshes[gltf.nodes[mesh_nodes[0]].mesh]
        targets = list((mesh.extras or {}).get("targetNames", []))
        gltf.extensionsUsed = sorted(set(gltf.extensionsUsed or []) | {"VRMC_vrm"})
        gltf.extensions = dict(gltf.extensions or {})
        gltf.extensions["VRMC_vrm"] = {
            "specVersion": "1.0",
            "meta": dict(meta),
            "humanoid": {"humanBones": {bone: {"node": node_of[joint]} for bone, joint in humanoid_bones.items()}},
            "expressions": vrm_expressions(targets, mesh_nodes[0] if len(mesh_nodes) == 1 else mesh_nodes),
        }
        gltf.save_binary(str(tmp))
    return path
