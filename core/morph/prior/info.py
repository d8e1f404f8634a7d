"""``morph prior info``: the counts a user checks before using a prior, as one JSON-able dict.

Works for a prior file (``LinearModel``) and for any constructed ``GeometricPrior``; the PCA
facts (variance explained, source, sampler) come from the file metadata where there is one.
"""

from __future__ import annotations

from pathlib import Path

import torch

from .file import LinearModel, load_prior, prior_digest

__all__ = ["prior_info", "describe_prior", "describe_model"]

_METADATA_KEYS = ("name", "source", "sampler", "seed", "num_shapes", "basis", "basis_units",
                  "train_reconstruction_rms_m", "template",
                  # how the expression targets are named (ictface: ARKit's names or ICT's own)
                  "expression_names_mode", "arkit_shapes", "arkit_missing", "arkit_summed",
                  "ict_only_expressions")
#: the humanoid capability (morph.protocols.HumanoidPrior), where the file records it
_RIG_KEYS = ("rig", "rest_pose", "rest_arm_angle_deg", "humanoid_bones")


def _components_for(ratios: list[float], fraction: float) -> int | None:
    total = 0.0
    for index, ratio in enumerate(ratios):
        total += ratio
        if total >= fraction:
            return index + 1
    return None


def _describe(topology, lower: torch.Tensor, upper: torch.Tensor, mean: torch.Tensor,
              num_joints: int, metadata: dict, model: LinearModel | None = None) -> dict:
    weights = topology.skin_weights
    max_influences = int((weights > 0).sum(dim=1).max()) if weights is not None else 0
    ratios = metadata.get("explained_variance") or []
    info = {
        "vertices": topology.num_vertices,
        "triangles": topology.num_triangles,
        "polygons": int(topology.polygon_sizes.numel()),
        "quads": topology.num_quads,
        "polygon_triangles": topology.num_polygon_triangles,
        "uvs": int(topology.uvs.shape[0]),
        "udim_tiles": topology.udim_tiles,
        "num_coefficients": int(lower.numel()),
        "bounds": {"lower": [round(float(v), 6) for v in lower],
                   "upper": [round(float(v), 6) for v in upper]},
        "joints": num_joints,
        # template points beyond the mesh (helper geometry that layers bind to) and the template's size
        "helpers": model.num_helpers if model is not None else 0,
        "template_vertices": model.num_template_vertices if model is not None else topology.num_vertices,
        "max_skin_influences": max_influences,
        "expressions": len(topology.expression_names),
        "vertex_groups": sorted(topology.vertex_groups),
        "mean_shape_bounds_m": {"min": [round(float(v), 4) for v in mean.min(dim=0).values],
                                "max": [round(float(v), 4) for v in mean.max(dim=0).values]},
        "variance_explained": metadata.get("explained_variance_total"),
        "components_for_99_percent": _components_for(ratios, 0.99) if ratios else None,
        "components_for_99_99_percent": _components_for(ratios, 0.9999) if ratios else None,
    }
    info.update({key: metadata[key] for key in _METADATA_KEYS if key in metadata})
    info.update({key: metadata[key] for key in _RIG_KEYS if key in metadata})
    if topology.joint_names:
        info["joint_names"] = list(topology.joint_names)
    return info


def describe_model(model: LinearModel) -> dict:
    """Info dict of a prior file's model."""
    joints = 0 if model.joint_mean is None else int(model.joint_mean.shape[0])
    return _describe(model.topology, model.lower, model.upper, model.mean, joints, model.metadata, model)


def describe_prior(prior) -> dict:
    """Info dict of a constructed GeometricPrior (a LinearPrior's file metadata included)."""
    lower, upper = prior.bounds
    model = getattr(prior, "model", None)
    model = model if isinstance(model, LinearModel) else None
    metadata = model.metadata if model is not None else {}
    with torch.no_grad():
        mean = prior.vertices(torch.zeros(1, prior.num_coefficients, device=lower.device))[0].cpu()
    joints = len(prior.topology.joint_names)
    info = _describe(prior.topology, lower.cpu(), upper.cpu(), mean, joints, metadata, model)
    for key in ("rig", "rest_pose", "humanoid_bones"):  # a plugin's own HumanoidPrior attributes
        value = getattr(prior, key, None)
        if value:
            info[key] = dict(value) if key == "humanoid_bones" else value
    info.update(plugin=prior.name, version=getattr(prior, "version", ""),
                prompt_template=prior.prompt_template)
    return info


def prior_info(name_or_path: str, settings: dict | None = None) -> dict:
    """A prior file path, or the name of a geometry plugin (constructed with its default config,
    updated by ``settings``: Config field -> value, e.g. ``{"rig": "game_engine"}``)."""
    path = Path(name_or_path)
    if path.suffix == ".safetensors" or path.is_file():
        model = load_prior(path)
        info = describe_model(model)
        info.update(path=str(path.resolve()), content_sha256=prior_digest(path, model),
                    file_mb=round(path.stat().st_size / 2**20, 2))
        return info
    from ..config import default_plugin

    return describe_prior(default_plugin("geometry", name_or_path, settings))
