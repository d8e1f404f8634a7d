"""The prior file: one versioned ``.safetensors`` file holding a linear 3DMM and its template.

Layout (tensors, all little-endian, CPU):

    mean                [N, 3]  float32   mean shape, world frame (z-up, metres, facing −y)
    basis               [K, N, 3] float32 component k (a coefficient of 1 adds basis[k])
    lower, upper        [K]     float32   box bounds (AABB of the projected data, or fixed)
    triangles           [F, 3]  int64     render triangles
    polygon_sizes       [P]     int64     3 or 4
    polygon_vertices    [C]     int64
    uvs                 [T, 2]  float32   UDIM-offset UVs
    polygon_uvs         [C]     int64
    triangle_uvs        [F, 3]  int64
    triangle_polygon    [F]     int64
    skin_joints/skin_weights [N, I]       optional
    joint_mean          [J, 3]  float32   optional: joints = joint_mean + Σ c_k joint_basis[k]
    joint_basis         [K, J, 3] float32 optional
    helper_mean         [H, 3]  float32   optional: template points the mesh lacks (MakeHuman's helper
    helper_basis        [K, H, 3] float32   geometry), helpers = helper_mean + Σ c_k helper_basis[k]
    template_map        [T]     int64     optional, with the helpers: template vertex t is row
                                          template_map[t] of cat(vertices [N], helpers [H])
    expression_deltas   [E, N, 3] float32 optional
    group.<name>        [n]     int64     vertex groups

The safetensors header metadata holds ``format`` = "morph-prior", ``format_version``,
``json``: name, source, sampler, seed, explained_variance, basis_units, joint names/parents,
expression names and anything else the builder records, and ``content_sha256``: a digest of
the tensors and that JSON. The file's own bytes are not reproducible (safetensors writes its
header keys in hash-map order), so the content digest is what identifies a prior: the same
build gives the same digest on every machine. ``load_prior`` puts it in
``metadata["content_sha256"]``.

The helper tensors are optional (all three or none): a file without them loads as before, and its
template is its mesh (``LinearPrior.template_vertices`` returns the vertices). They keep
``FORMAT_VERSION`` at 1: an older morph reads such a file and ignores them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from ..atomic import atomic_path
from ..digest import file_sha256
from ..errors import PriorFileError
from ..input_paths import path_problem
from ..types import MeshTopology

__all__ = ["FORMAT", "FORMAT_VERSION", "LinearModel", "save_prior", "load_prior", "file_sha256", "prior_digest"]

FORMAT = "morph-prior"
FORMAT_VERSION = 1

_TOPOLOGY_FIELDS = ("triangles", "polygon_sizes", "polygon_vertices", "uvs", "polygon_uvs",
                    "triangle_uvs", "triangle_polygon")
_INFO_FIELDS = ("num_vertices", "joint_names", "joint_parents", "expression_names")


@dataclass(eq=False)
class LinearModel:
    """A linear 3DMM: vertices = mean + Σ_k c_k basis[k], joints and helpers likewise. See the module doc."""

    mean: torch.Tensor
    basis: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    topology: MeshTopology
    joint_mean: torch.Tensor | None = None
    joint_basis: torch.Tensor | None = None
    metadata: dict = field(default_factory=dict)
    helper_mean: torch.Tensor | None = None
    helper_basis: torch.Tensor | None = None
    template_map: torch.Tensor | None = None

    @property
    def num_coefficients(self) -> int:
        return int(self.basis.shape[0])

    @property
    def num_vertices(self) -> int:
        return int(self.mean.shape[0])

    @property
    def num_helpers(self) -> int:
        """H, the template points beyond the mesh's vertices (0 without helpers)."""
        return 0 if self.helper_mean is None else int(self.helper_mean.shape[0])

    @property
    def num_template_vertices(self) -> int:
        """T, the template's vertex count (N without helpers)."""
        return self.num_vertices if self.template_map is None else int(self.template_map.numel())


def _content_sha256(tensors: dict[str, torch.Tensor], info_json: str) -> str:
    digest = hashlib.sha256()
    for name in sorted(tensors):
        tensor = tensors[name]
        digest.update(f"{name}:{tensor.dtype}:{tuple(tensor.shape)}".encode())
        digest.update(tensor.numpy().tobytes())
    digest.update(info_json.encode())
    return digest.hexdigest()


def prior_digest(path: str | Path, model: LinearModel | None = None) -> str:
    """The content digest of a prior file (its ``content_sha256``; the file hash for older files)."""
    stored = (model.metadata if model is not None else load_prior(path).metadata).get("content_sha256")
    return stored or file_sha256(path)


def save_prior(path: str | Path, model: LinearModel) -> Path:
    """Write ``model`` atomically to ``path`` (``.safetensors``)."""
    from safetensors.torch import save_file

    topo = model.topology
    tensors = {"mean": model.mean, "basis": model.basis, "lower": model.lower, "upper": model.upper}
    tensors.update({name: getattr(topo, name) for name in _TOPOLOGY_FIELDS})
    optional = {"skin_joints": topo.skin_joints, "skin_weights": topo.skin_weights,
                "joint_mean": model.joint_mean, "joint_basis": model.joint_basis,
                "helper_mean": model.helper_mean, "helper_basis": model.helper_basis,
                "template_map": model.template_map, "expression_deltas": topo.expression_deltas}
    tensors.update({k: v for k, v in optional.items() if v is not None})
    tensors.update({f"group.{k}": v for k, v in topo.vertex_groups.items()})
    # clone: safetensors refuses tensors that share storage (e.g. a group sliced from another)
    tensors = {k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()}
    info = {k: v for k, v in model.metadata.items() if k != "content_sha256"}
    info.update(joint_names=list(topo.joint_names), joint_parents=list(topo.joint_parents),
                expression_names=list(topo.expression_names), num_vertices=topo.num_vertices)
    info_json = json.dumps(info, sort_keys=True)
    header = {"format": FORMAT, "format_version": str(FORMAT_VERSION), "json": info_json,
              "content_sha256": _content_sha256(tensors, info_json)}
    path = Path(path)
    # safetensors removes its partial file before it raises: the size lets a full disk be recognised
    expected = sum(v.numel() * v.element_size() for v in tensors.values()) + len(info_json) + (1 << 16)
    with atomic_path(path, expected_bytes=expected) as tmp:
        save_file(tensors, str(tmp), metadata=header)
    return path


def load_prior(path: str | Path) -> LinearModel:
    """Read a prior file; truncated, foreign or future-version files raise ``PriorFileError``."""
    from safetensors import safe_open

    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise PriorFileError(f"prior file {path} {problem}; build one with `morph prior build`")
    try:
        with safe_open(str(path), framework="pt") as handle:
            header = handle.metadata() or {}
            tensors = {key: handle.get_tensor(key) for key in handle.keys()}
    except Exception as exc:  # safetensors raises several types for damaged files
        raise PriorFileError(f"{path} is not a readable morph prior file ({exc}); "
                             f"it may be truncated — rebuild it with `morph prior build`") from exc
    if header.get("format") != FORMAT:
        raise PriorFileError(f"{path} is a safetensors file but not a morph prior "
                             f"(format={header.get('format')!r}); build one with `morph prior build`")
    version = int(header.get("format_version", "0"))
    if version > FORMAT_VERSION:
        raise PriorFileError(f"{path} has prior format version {version}; this morph reads up to "
                             f"{FORMAT_VERSION}: upgrade morph")
    missing = [key for key in ("mean", "basis", "lower", "upper", *_TOPOLOGY_FIELDS) if key not in tensors]
    try:
        info = json.loads(header["json"])
        missing += [key for key in _INFO_FIELDS if key not in info]
    except (KeyError, ValueError) as exc:
        raise PriorFileError(f"{path} has a damaged metadata header ({exc}); rebuild it with "
                             f"`morph prior build`") from exc
    if missing:
        raise PriorFileError(f"{path} lacks {', '.join(missing)}; it was not written by "
                             f"`morph prior build` (or is damaged): rebuild it")
    _check_helpers(path, tensors)
    if "content_sha256" in header:
        info["content_sha256"] = header["content_sha256"]
    groups = {k[len("group."):]: v for k, v in tensors.items() if k.startswith("group.")}
    topology = MeshTopology(
        **{name: tensors[name] for name in _TOPOLOGY_FIELDS},
        num_vertices=int(info.pop("num_vertices")),
        skin_joints=tensors.get("skin_joints"), skin_weights=tensors.get("skin_weights"),
        joint_names=tuple(info.pop("joint_names")), joint_parents=tuple(info.pop("joint_parents")),
        expression_names=tuple(info.pop("expression_names")),
        expression_deltas=tensors.get("expression_deltas"), vertex_groups=groups)
    return LinearModel(mean=tensors["mean"], basis=tensors["basis"], lower=tensors["lower"],
                       upper=tensors["upper"], topology=topology, joint_mean=tensors.get("joint_mean"),
                       joint_basis=tensors.get("joint_basis"), metadata=info,
                       helper_mean=tensors.get("helper_mean"), helper_basis=tensors.get("helper_basis"),
                       template_map=tensors.get("template_map"))


def _check_helpers(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """PriorFileError unless the optional helper tensors are all absent or all present and consistent."""
    names = ("helper_mean", "helper_basis", "template_map")
    present = [name for name in names if name in tensors]
    if not present:
        return
    if len(present) < len(names):
        missing = ", ".join(name for name in names if name not in tensors)
        raise PriorFileError(f"{path} has {', '.join(present)} but lacks {missing}; it is damaged: rebuild it "
                             f"with `morph prior build`")
    mean, basis, template_map = (tensors[name] for name in names)
    rows = int(tensors["mean"].shape[0]) + int(mean.shape[0])
    if (basis.shape[0] != tensors["basis"].shape[0] or tuple(basis.shape[1:]) != tuple(mean.shape)
            or template_map.ndim != 1 or template_map.numel() == 0
            or int(template_map.min()) < 0 or int(template_map.max()) >= rows):
        raise PriorFileError(f"{path} has inconsistent helper tensors (helper_mean {list(mean.shape)}, "
                             f"helper_basis {list(basis.shape)}, template_map {list(template_map.shape)} "
                             f"over {rows} rows); rebuild it with `morph prior build`")
