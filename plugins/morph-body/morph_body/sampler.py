"""The body dataset: adult humanoids sampled from MakeHuman through ``anny``.

The thesis built its prior from 236 artist-sculpted adults. This sampler draws the same kind of
set from MakeHuman's blend shapes (CC0), one shape per seed pair, so it is reproducible and a
prefix of a larger sample equals the smaller one:

* sample ``i`` of seed ``s`` uses ``numpy.random.default_rng(SeedSequence([s, i]))``;
* phenotypes: gender, muscle, weight, height, proportions, cup size, firmness ~ U(0, 1);
  age ~ U(2/3, 1) (anny's anchors: 2/3 young adult, 1 old) — adults only, every gender and build;
  the three MakeHuman ethnic mixes (african, asian, caucasian) ~ Dirichlet(1, 1, 1);
* local changes: every one of anny's 254 "default" local changes (nose, mouth, ears, eyes, chin,
  torso, limbs…, all but the nipple ones) ~ N(0, 0.3²), with left/right pairs sharing one draw plus
  N(0, 0.05²) per side (faces stay near-symmetric), clipped to [−1, 1]; so faces and bodies vary
  in detail, not only in size;
* facial actions (ARKit) stay 0: the shapes are neutral; the 52 actions become the prior's
  expression targets instead (they are linear blend shapes, so one delta serves every identity).

Each shape is anny's rest pose (``out["rest_vertices"]``, bone heads from
``out["rest_bone_poses"]``) on the ``anny-quads`` topology (13,718 vertices, 13,710 quads:
body, eyes and tongue; the same vertex set as anny's triangle topology) with one of the rigs
in :data:`RIGS` (default: anny's own 104-bone ``anny`` rig), translated so the lowest body vertex
lies on the ground plane z = 0. Every rig is an MPFB2 rig placed on MakeHuman's joint cubes,
so its bone heads are linear in the blend shapes and follow each shape; its skin weights are
the rig's own MPFB2 weights (all influences). Frame: z-up, metres, facing −y (anny's own).

Helpers: the forward pass runs on anny's ``anny-quads-full`` topology — all 19,158 vertices of
MakeHuman's base mesh ``hm08`` in its own order, the blend shapes applied to the helper geometry
too (tights, skirt, hair cap, eyelash strips, teeth, joint cubes), which garments and long hair
bind to. The body rows are taken through the ``anny-quads`` model's ``base_mesh_vertex_indices``
(the hm08 vertices it keeps), so the body is the one that model gives (to rounding); the other
5,440 rows are the shape's ``helpers`` and ``template_map`` puts all of them back in hm08 order
(:class:`morph.prior.ShapeSet`). The ground offset comes from the body rows only (some helpers
hang below the feet). One forward pass per batch; topology, skin weights and groups come from the
``anny-quads`` model.

anny is imported only here, only when shapes are sampled (its first construction unpacks
~0.9 GB of MakeHuman data into ``ANNY_CACHE_DIR``, default ``~/.cache/anny``, in about a minute;
the full topology adds ~0.55 GB per rig).
"""

from __future__ import annotations

import functools
import importlib.metadata
from dataclasses import dataclass

import numpy as np
import torch

from morph.errors import TopologyMismatchError
from morph.prior import ProgressCallback, ShapeSet, no_progress, topology_from_polygons

__all__ = ["SAMPLER_VERSION", "ANNY_SETTINGS", "FULL_TOPOLOGY", "TEMPLATE", "RIGS", "anny_settings",
           "sample_parameters", "sample_shapes", "anny_model", "anny_full_model", "TemplateRows", "template_rows"]

#: bump when the samples or the template attributes change (it is part of the prior cache key);
#: 4: the prior carries hm08's helper vertices
SAMPLER_VERSION = 4
#: anny's topology with every hm08 vertex (``-full``: no vertex dropped for lacking a face)
FULL_TOPOLOGY = "anny-quads-full"
#: the template whose vertex numbering ``template_vertices`` follows (MakeHuman's base mesh)
TEMPLATE = "hm08"
#: how far anny's full template may stand from ``base.obj`` (metres): it is that file, transformed
TEMPLATE_TOLERANCE_M = 1e-6
ANNY_SETTINGS = dict(rig="anny", topology="anny-quads", local_changes="default", phenotypes="all",
                     facial_actions="all", phenotype_blendshapes="original", skinning_method="lbs")
#: morph's rig name -> anny's rig spec. ``default`` is MPFB2's full default rig (anny calls it
#: ``makehuman``); ``anny`` is that rig pruned by anny (no tongue, breast, face or unweighted bones).
#: MPFB2's ``default_no_toes`` ships no weights, so it is not offered.
RIGS = {"anny": "anny", "default": "makehuman", "game_engine": "game_engine", "mixamo": "mixamo",
        "cmu_mb": "cmu_mb"}
LOCAL_CHANGE_SIGMA = 0.3
ASYMMETRY_SIGMA = 0.05
AGE_RANGE = (2 / 3, 1.0)
BATCH = 16
#: anny's body-part segmentation labels -> vertex group names
GROUP_LABELS = {"head": ["head"], "body": ["body"], "hand.L": ["hand.L"], "hand.R": ["hand.R"],
                "foot.L": ["foot.L"], "foot.R": ["foot.R"], "eye.L": ["eye_front.L", "eye_back.L"],
                "eye.R": ["eye_front.R", "eye_back.R"], "mouth_cavity": ["mouth_cavity"],
                "tongue": ["tongue"]}
_UNIFORM = ("gender", "muscle", "weight", "height", "proportions", "cupsize", "firmness")
_RACES = ("african", "asian", "caucasian")


def anny_version() -> str:
    """anny's version: the installed one, else the one morph-body pins (``anny==X``).

    The cached prior's file name covers it, and a machine that only loads the built prior (the
    GPU-check kit leaves anny and its 150 MB of warp-lang out) must find the same file.
    """
    try:
        return importlib.metadata.version("anny")
    except importlib.metadata.PackageNotFoundError:
        for requirement in importlib.metadata.requires("morph-body") or ():
            name, _, version = requirement.partition("==")
            if name.strip().lower() == "anny" and version:
                return version.split(";")[0].strip()
        raise


def anny_settings(rig: str = "anny") -> dict:
    """The arguments of ``anny.Anny`` for a rig of :data:`RIGS`."""
    return {**ANNY_SETTINGS, "rig": RIGS[rig]}


@functools.lru_cache(maxsize=2)
def anny_model(rig: str = "anny"):
    """The anny model used for sampling with ``rig`` (float64 as anny builds it; cached per process)."""
    from anny import Anny

    return Anny(**anny_settings(rig)).eval()


@functools.lru_cache(maxsize=2)
def anny_full_model(rig: str = "anny"):
    """anny on :data:`FULL_TOPOLOGY` with ``rig``: the sampler's forward pass (float64; cached per process)."""
    from anny import Anny

    return Anny(**{**anny_settings(rig), "topology": FULL_TOPOLOGY}).eval()


@dataclass(frozen=True)
class TemplateRows:
    """Where the prior's mesh and helpers sit among the template's vertices (int64 tensors).

    Attributes:
        body: [N] the hm08 index of each mesh vertex (anny-quads' ``base_mesh_vertex_indices``).
        helpers: [H] the hm08 indices no mesh face uses, ascending.
        template_map: [T] hm08 vertex t -> row of ``cat(mesh vertices, helpers)``.
    """

    body: torch.Tensor
    helpers: torch.Tensor
    template_map: torch.Tensor


def template_rows(model, full_model) -> TemplateRows:
    """The rows of ``full_model``'s output that are ``model``'s vertices, and the rest (the helpers).

    Checks that ``full_model``'s template is hm08 in ``base.obj``'s order and that its rows at
    ``model.base_mesh_vertex_indices`` are ``model``'s template: otherwise anny changed, and the
    helpers would not be where bindings expect them.
    """
    from .assets_check import base_mesh_vertices

    template = full_model.template_vertices.double()
    base = torch.as_tensor(base_mesh_vertices())
    if template.shape != base.shape or float((template - base).abs().max()) > TEMPLATE_TOLERANCE_M:
        raise TopologyMismatchError(f"anny's {FULL_TOPOLOGY!r} template ({template.shape[0]} vertices) is not "
                                    f"{TEMPLATE}'s base.obj ({base.shape[0]}) in its order; the helpers cannot be "
                                    f"placed: use anny=={anny_version()} as morph-body pins it")
    same = ("bone_labels", "phenotype_labels", "local_change_labels")
    differ = [name for name in same if list(getattr(model, name)) != list(getattr(full_model, name))]
    if differ:  # the joints and the sampled parameters come from one model, the skeleton's names from the other
        raise TopologyMismatchError(f"anny's {FULL_TOPOLOGY!r} and {ANNY_SETTINGS['topology']!r} models differ in "
                                    f"{', '.join(differ)}; use anny=={anny_version()} as morph-body pins it")
    body = model.base_mesh_vertex_indices.long().cpu()
    if float((template[body] - model.template_vertices.double()).abs().max()) > TEMPLATE_TOLERANCE_M:
        raise TopologyMismatchError(f"anny's {ANNY_SETTINGS['topology']!r} vertices are not the {FULL_TOPOLOGY!r} "
                                    f"rows its base_mesh_vertex_indices name; use anny=={anny_version()}")
    is_helper = torch.ones(template.shape[0], dtype=torch.bool)
    is_helper[body] = False
    helpers = torch.nonzero(is_helper).squeeze(1)
    template_map = torch.empty(template.shape[0], dtype=torch.int64)
    template_map[body] = torch.arange(body.numel())
    template_map[helpers] = body.numel() + torch.arange(helpers.numel())
    return TemplateRows(body=body, helpers=helpers, template_map=template_map)


def _pair_key(label: str) -> str:
    return label[2:] if label.startswith(("l-", "r-")) else label


def sample_parameters(index: int, seed: int, phenotype_labels: list[str],
                      local_change_labels: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Phenotype [len(phenotype_labels)] and local-change [len(local_change_labels)] values of one shape."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    values = {label: rng.uniform(0.0, 1.0) for label in _UNIFORM}
    values["age"] = rng.uniform(*AGE_RANGE)
    values.update(zip(_RACES, rng.dirichlet(np.ones(len(_RACES)))))
    phenotypes = np.array([values[label] for label in phenotype_labels])
    shared: dict[str, float] = {}
    for key in map(_pair_key, local_change_labels):
        shared.setdefault(key, rng.normal(0.0, LOCAL_CHANGE_SIGMA))
    asymmetry = rng.normal(0.0, ASYMMETRY_SIGMA, size=len(local_change_labels))
    sided = np.array([label.startswith(("l-", "r-")) for label in local_change_labels])
    local = np.array([shared[_pair_key(label)] for label in local_change_labels]) + asymmetry * sided
    return phenotypes, np.clip(local, -1.0, 1.0)


def _vertex_groups(model) -> dict[str, torch.Tensor]:
    """Body parts from anny's UV segmentation; ``nose_tip``: the front-most (−y) vertex of the head
    on MakeHuman's base mesh, so it does not depend on the sample."""
    from anny.face_segmentation import get_face_segmentation_mask

    faces = model.faces.long()
    groups = {name: torch.unique(faces[get_face_segmentation_mask(model, labels)])
              for name, labels in GROUP_LABELS.items()}
    head = groups["head"]
    groups["nose_tip"] = head[model.template_vertices[head, 1].argmin()].reshape(1).clone()
    return groups


def _topology(model):
    faces = model.faces.long()
    weights = model.vertex_bone_weights.double()
    weights = (weights / weights.sum(dim=1, keepdim=True)).float()  # rows sum to 1 in float32
    joints = torch.where(weights > 0, model.vertex_bone_indices.long(), 0)  # padding slots -> joint 0, weight 0
    expressions = [i for i, label in enumerate(model.blendshape_labels) if label.startswith("facial_action:")]
    return topology_from_polygons(
        polygon_sizes=torch.full((faces.shape[0],), faces.shape[1], dtype=torch.int64),
        polygon_vertices=faces.reshape(-1), uvs=model.texture_coordinates.float(),
        polygon_uvs=model.face_texture_coordinate_indices.long().reshape(-1),
        num_vertices=model.template_vertices.shape[0],
        vertex_groups=_vertex_groups(model),
        skin_joints=joints, skin_weights=weights,
        joint_names=tuple(model.bone_labels), joint_parents=tuple(int(p) for p in model.bone_parents),
        expression_names=tuple(model.facial_action_labels),
        expression_deltas=model.blendshapes[expressions].float())


def rig_metadata(rig: str, joint_names: tuple[str, ...], joint_parents: tuple[int, ...],
                 mean_heads: np.ndarray) -> dict:
    """The humanoid capability recorded in the prior file: rig name, humanoid map, rest pose
    (measured from the mean shape's upper arms) and the arms' angle below the horizontal."""
    from morph.rigs.humanoid import arm_angle_deg, humanoid_for, humanoid_map_problems, rest_pose_of

    humanoid = humanoid_for(rig, joint_names)
    problems = humanoid_map_problems(humanoid, joint_names, joint_parents)
    if problems:  # the tables are morph's own: a problem here is a bug, not a user error
        raise AssertionError(f"humanoid map of rig {rig!r}: {problems}")
    angle = arm_angle_deg(mean_heads, joint_names, humanoid)
    return {"rig": rig, "humanoid_bones": humanoid, "rest_pose": rest_pose_of(mean_heads, joint_names, humanoid),
            "rest_arm_angle_deg": round(angle, 2)}


def sample_shapes(num_shapes: int, seed: int, progress: ProgressCallback = no_progress,
                  rig: str = "anny") -> ShapeSet:
    """Sample ``num_shapes`` adult bodies (see the module doc) with the template's attributes and helpers."""
    stage = f"anny: loading MakeHuman data and the {rig!r} rig (first time ~1 min)"
    progress(stage, 0, 0)
    model, full_model = anny_model(rig), anny_full_model(rig)
    rows = template_rows(model, full_model)
    progress(stage, 1, 1)
    params = [sample_parameters(i, seed, full_model.phenotype_labels, full_model.local_change_labels)
              for i in range(num_shapes)]
    vertices = torch.empty(num_shapes, rows.body.numel(), 3, dtype=torch.float64)
    helpers = torch.empty(num_shapes, rows.helpers.numel(), 3, dtype=torch.float64)
    joints = torch.empty(num_shapes, len(model.bone_labels), 3, dtype=torch.float64)
    stage = f"sampling {num_shapes} bodies"
    progress(stage, 0, num_shapes)
    with torch.no_grad():
        for start in range(0, num_shapes, BATCH):
            chunk = params[start:start + BATCH]
            dtype = full_model.dtype
            out = full_model(phenotype_kwargs=torch.as_tensor(np.stack([p for p, _ in chunk]), dtype=dtype),
                             local_changes_kwargs=torch.as_tensor(np.stack([c for _, c in chunk]), dtype=dtype))
            rest = out["rest_vertices"].double()
            body = rest[:, rows.body]
            ground = body[..., 2].min(dim=1).values  # [B]: the lowest body point -> z = 0
            offset = torch.zeros(len(chunk), 1, 3, dtype=torch.float64)
            offset[:, 0, 2] = ground
            vertices[start:start + len(chunk)] = body - offset
            helpers[start:start + len(chunk)] = rest[:, rows.helpers] - offset
            joints[start:start + len(chunk)] = out["rest_bone_poses"][..., :3, 3].double() - offset
            progress(stage, start + len(chunk), num_shapes)
    topology = _topology(model)
    metadata = {"source": f"MakeHuman via anny {anny_version()}", "sampler": "body",
                "sampler_version": SAMPLER_VERSION, "seed": seed, "anny_settings": anny_settings(rig),
                "anny_sampling_topology": FULL_TOPOLOGY, "template": TEMPLATE,
                "num_helpers": int(rows.helpers.numel()), "num_template_vertices": int(rows.template_map.numel()),
                "local_change_sigma": LOCAL_CHANGE_SIGMA, "age_range": list(AGE_RANGE)}
    metadata.update(rig_metadata(rig, topology.joint_names, topology.joint_parents,
                                 joints.mean(dim=0).numpy()))
    return ShapeSet(vertices=vertices, topology=topology, joints=joints,
                    names=tuple(f"body seed {seed} #{i}" for i in range(num_shapes)), metadata=metadata,
                    helpers=helpers, template_map=rows.template_map)
