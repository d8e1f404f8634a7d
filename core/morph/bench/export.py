"""``morph bench export``: OBJ / GLB / validator times on a mesh the size of the body prior.

The mesh is synthetic (no prior data needed): a quad grid of about 13.9k vertices and 27.7k
triangles like MakeHuman's 13.7k / 27.4k, 104 joints (anny's default rig) with 9 influences on
every vertex (the worst case), one UDIM tile with a 1024² albedo, and optionally 53 expression
targets (ICT's ARKit set). ``quick``: a 40×40 grid and a 256² texture.

The material channels are timed on the same mesh: the occlusion (128 directions, 1024² maps,
:mod:`morph.render.occlusion`), the whole ORM bake at the albedo's size (:mod:`morph.render.orm`)
and a GLB carrying it, with the ``torch`` renderer.
"""

from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import torch

from .timing import measure_ms
from ..types import MeshTopology

__all__ = ["run", "synthetic_topology"]


def synthetic_topology(side: int, num_joints: int = 104, influences: int = 9, expressions: int = 53,
                       seed: int = 0) -> tuple[np.ndarray, MeshTopology, np.ndarray]:
    """(verts_world [N, 3], topology, joints_world [J, 3]) of a side×side quad grid, wavy, rigged."""
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(np.arange(side + 1), np.arange(side + 1), indexing="ij"), -1).reshape(-1, 2)
    count = len(grid)
    verts = np.c_[grid[:, 0] * 0.01, np.sin(grid[:, 1] * 0.1) * 0.05, grid[:, 1] * 0.01].astype(np.float32)
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    corner = (i * (side + 1) + j).reshape(-1)
    quads = np.stack([corner, corner + side + 1, corner + side + 2, corner + 1], axis=1)
    triangles = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    skin_joints = np.argsort(rng.random((count, num_joints)), axis=1)[:, :influences]
    skin_weights = rng.random((count, influences))
    skin_weights /= skin_weights.sum(axis=1, keepdims=True)
    parents = tuple([-1] + [int(rng.integers(0, k)) for k in range(1, num_joints)])
    deltas = (rng.standard_normal((expressions, count, 3)) * 0.001).astype(np.float32)
    tensor = torch.as_tensor
    topology = MeshTopology(
        triangles=tensor(triangles), polygon_sizes=tensor(np.full(len(quads), 4)),
        polygon_vertices=tensor(quads.reshape(-1)), uvs=tensor((grid / side * 0.98 + 0.01).astype(np.float32)),
        polygon_uvs=tensor(quads.reshape(-1)), triangle_uvs=tensor(triangles),
        triangle_polygon=tensor(np.concatenate([np.arange(len(quads))] * 2)), num_vertices=count,
        skin_joints=tensor(skin_joints), skin_weights=tensor(skin_weights.astype(np.float32)),
        joint_names=tuple(f"joint{k}" for k in range(num_joints)), joint_parents=parents,
        expression_names=tuple(f"expression{k}" for k in range(expressions)),
        expression_deltas=tensor(deltas) if expressions else None)
    return verts, topology, rng.random((num_joints, 3)).astype(np.float32)


def _materials(folder: Path, verts: np.ndarray, topology: MeshTopology, textures: dict, joints: np.ndarray,
               texture_side: int, repeats: int) -> dict:
    """Occlusion, ORM bake and a GLB with the ORM texture, in ms (the synthetic mesh has no region data)."""
    from types import SimpleNamespace

    from ..config import default_plugin
    from ..export import write_glb
    from ..render.occlusion import vertex_occlusion
    from ..render.orm import bake_orm

    renderer = default_plugin("renderer", "torch")
    verts_world, triangles = torch.as_tensor(verts), topology.triangles
    asset = SimpleNamespace(topology=topology)  # a prior without material regions: morph's default
    orm = bake_orm(asset, verts_world, texture_side, renderer)  # also the kernels' first compile
    repeats = max(1, repeats // 2)
    return {"occlusion": measure_ms(lambda: vertex_occlusion(verts_world, triangles, renderer), repeats, 0),
            "bake_orm": measure_ms(lambda: bake_orm(asset, verts_world, texture_side, renderer), repeats, 0),
            "write_glb_skinned_orm": measure_ms(
                lambda: write_glb(folder / "o.glb", verts, topology, textures, joints, orm=orm), repeats, 1)}


def run(quick: bool = False) -> dict:
    from ..export import validate_gltf, validator_unavailable_reason, write_glb, write_obj

    side, texture_side, repeats = (40, 256, 3) if quick else (117, 1024, 5)
    verts, topology, joints = synthetic_topology(side)
    rng = np.random.default_rng(1)
    textures = {1001: (rng.random((texture_side, texture_side, 3)) * 255).astype(np.uint8)}
    no_expressions = dataclasses.replace(topology, expression_names=(), expression_deltas=None)
    result = {"vertices": topology.num_vertices, "triangles": topology.num_triangles,
              "joints": len(topology.joint_names), "influences": 9, "texture_side": texture_side}
    with tempfile.TemporaryDirectory(prefix="morph-bench-export-") as tmp:
        folder = Path(tmp)
        result["write_obj"] = measure_ms(lambda: write_obj(folder / "m.obj", verts, topology), repeats, 1)
        result["write_glb_skinned"] = measure_ms(
            lambda: write_glb(folder / "s.glb", verts, no_expressions, textures, joints), repeats, 1)
        result["write_glb_skinned_53_targets"] = measure_ms(
            lambda: write_glb(folder / "t.glb", verts, topology, textures, joints), repeats, 1)
        result["glb_megabytes"] = round((folder / "t.glb").stat().st_size / 1e6, 2)
        result.update(_materials(folder, verts, no_expressions, textures, joints, texture_side, repeats))
        reason = validator_unavailable_reason(required=False)
        if reason is None:
            result["validate_glb_53_targets"] = measure_ms(lambda: validate_gltf(folder / "t.glb"), 1, 0)
            result["validator_errors"] = validate_gltf(folder / "t.glb")["issues"]["numErrors"]
        else:
            result["validate_glb_53_targets"] = f"skipped: {reason}"
    return result
