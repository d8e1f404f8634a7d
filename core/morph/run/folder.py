"""The run folder's format: its files, the completion marker, and reading a folder back.

Layout (docs/architecture.md; docs/guides/making-an-asset.md lists every file)::

    mesh.obj, mesh.mtl          source polygons (quads kept), UDIM UVs, one material per tile
    textures/albedo.<UDIM>.png  baked albedo, one PNG per tile
    textures/orm.<UDIM>.png     occlusion, roughness, metalness (linear; GLB and USD read it)
    textures/roughness.<UDIM>.png, metalness.<UDIM>.png   its G and B alone, for the MTL
    mesh.glb                    triangulated, skinned (joints for this shape), morph targets
    mesh.usdc                   USD: source polygons, UDIM GeomSubsets + UsdPreviewSurface,
                                UsdSkel skeleton for this shape and blend shapes
                                (``run.export_shape_keys`` = N adds pc1..pcN to GLB and USD;
                                ``export.rest_pose`` = T re-binds OBJ, GLB and USD to a T pose)
    lods/<name>.obj|.mtl|.glb|.usdc, lods/textures/<name>.<kind>.<UDIM>.png
                                ``export.lods``: each proxy mesh on the same skeleton and rest
                                pose, its albedo baked from the same field (:mod:`.lod_outputs`)
    coefficients.json           prior name + version, K, σ(z) per component (pc1..pcK), bounds, z
    field.pt                    albedo field state_dict (textures can be re-baked)
    config.yaml                 the fully resolved configuration
    plugins.lock.json           plugin names, distributions, versions, torch/CUDA, seed
    turntable.png               front/left/back/right contact sheet
    run.json                    written last: status "complete", the file list with sizes and
                                SHA-256 — a folder without it is incomplete (interrupted or
                                still being written)

The writer is :mod:`morph.run.writer` (each file atomically, ``run.json`` last).
:func:`is_complete` and :func:`verify_hashes` tell a finished folder from an interrupted or
altered one; ``load_run`` reads a folder back (``RunRecord``) and ``rebuild_prior`` constructs its prior
through the registry from ``coefficients.json``'s prior name and ``config.yaml``'s geometry
section; a prior whose version differs from the recorded one gives a warning, because the same
coefficients may then give a different mesh.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..digest import file_sha256
from ..errors import MorphError, RunFolderError, TopologyMismatchError
from ..input_paths import path_problem
from ..export import read_png
from ..owned_folder import FolderKind

__all__ = ["output_folder", "RUN_MARKER", "RUN_FORMAT", "RUN_FORMAT_VERSION", "COEFFICIENTS_FORMAT", "RUN_FOLDER", "component_names",
           "prior_joints", "shape_key_count", "rest_pose_setting", "RunRecord", "read_json", "load_run", "rebuild_prior", "verify_hashes",
           "is_complete"]

RUN_MARKER = "run.json"
RUN_FORMAT = "morph-run"
RUN_FORMAT_VERSION = 1
COEFFICIENTS_FORMAT = "morph-coefficients"

#: every file a run (or ``morph edit`` / ``swap-texture``) writes; ``--overwrite`` deletes nothing else
RUN_FOLDER = FolderKind(
    "run", ("mesh.obj", "mesh.mtl", "mesh.glb", "mesh.usdc", "textures/albedo.*.png", "textures/orm.*.png",
            "textures/roughness.*.png", "textures/metalness.*.png", "preview/step_*.png",
            "coefficients.json", "field.pt", "config.yaml", "plugins.lock.json", "turntable.png", RUN_MARKER,
            "log.jsonl", "checkpoint.pt",
            "lods/*.obj", "lods/*.mtl", "lods/*.glb", "lods/*.usdc", "lods/textures/*.png"),
    legacy_proof="config.yaml", what="run folder")


def component_names(count: int) -> list[str]:
    """``["pc1", …, "pcK"]``: the names coefficients carry in files and on the command line."""
    return [f"pc{k + 1}" for k in range(count)]


def prior_joints(prior: Any, coefficients: torch.Tensor) -> torch.Tensor | None:
    """[J, 3] joints of ``prior`` for coefficients [K], or None for an unrigged prior."""
    from ..protocols import is_rigged

    if not is_rigged(prior):
        return None
    with torch.no_grad():
        return prior.joints(coefficients[None])[0]


def shape_key_count(config: Any | None) -> int:
    """``run.export_shape_keys`` of a run's config (0 without a config, or for configs older than the key)."""
    from ..config import recorded_value

    return int(recorded_value(config, "run.export_shape_keys", 0))


def rest_pose_setting(config: Any | None) -> str:
    """``export.rest_pose`` of a run's config: "A" (the rig's own rest; also without a config, or for
    configs older than the key) or "T" (re-bound, :mod:`morph.animation.rest_pose`)."""
    from ..config import recorded_value

    return str(recorded_value(config, "export.rest_pose", "A"))


@dataclass
class RunRecord:
    """A run folder read back. coefficients, z, lower, upper: [K] float32; textures: tile -> uint8 [H, W, 3]
    albedo; orm: tile -> uint8 [H, W, 3] ORM texture (empty for folders written before it existed)."""

    folder: Path
    prior_name: str
    prior_version: str
    coefficients: torch.Tensor
    z: torch.Tensor
    lower: torch.Tensor
    upper: torch.Tensor
    textures: dict[int, np.ndarray]
    config: Any | None = None  # DictConfig from config.yaml
    lock: dict | None = None
    manifest: dict = field(default_factory=dict)
    orm: dict[int, np.ndarray] = field(default_factory=dict)

    @property
    def num_coefficients(self) -> int:
        return int(self.coefficients.numel())

    @property
    def component_names(self) -> list[str]:
        return component_names(self.num_coefficients)

    @property
    def field_path(self) -> Path | None:
        path = self.folder / "field.pt"
        return path if path.is_file() else None


def read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise RunFolderError(f"{path.parent} has no {path.name}; it is not a complete morph run folder ({what})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise RunFolderError(f"{path} is not valid JSON ({exc}); the run folder is damaged") from exc
    if not isinstance(data, dict):
        raise RunFolderError(f"{path} must hold a JSON object; the run folder is damaged")
    return data


def _parse_coefficients(path: Path, document: dict) -> tuple[str, str, list[torch.Tensor]]:
    try:
        names = component_names(int(document["num_coefficients"]))
        values = [[float(document[key][n]) for n in names] for key in ("coefficients", "z")]
        bounds = [[float(document["bounds"][n][side]) for n in names] for side in (0, 1)]
        prior = document["prior"]
        name, version = str(prior["name"]), str(prior.get("version", ""))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise RunFolderError(f"{path} lacks or garbles {exc}; it was not written by morph (or is damaged)") from exc
    vectors = [torch.tensor(v, dtype=torch.float32) for v in values + bounds]
    if not all(math.isfinite(x) for v in values + bounds for x in v):
        raise RunFolderError(f"{path} holds non-finite coefficients; the run folder is damaged")
    return name, version, vectors


#: animation.json's entry naming the run it animates (a record of the source, not a config section)
_ANIMATED_RUN = "run"


def _animation_folder_message(folder: Path) -> str:
    """What to say of an animation folder (``morph animate``'s output) given where a run folder is expected."""
    try:
        record = json.loads((folder / "animation.json").read_text(encoding="utf-8"))
        made_from = record.get(_ANIMATED_RUN, {}).get("folder")
    except (OSError, ValueError, AttributeError):
        made_from = None
    source = f"the run it was made from: {made_from}" if made_from else "the run folder it was made from"
    return (f"{folder} is an animation folder (written by `morph animate`), not a run folder; pass {source} "
            f"(an animation folder is not resumed or overwritten by `morph run`)")


def load_run(folder: str | Path, require_complete: bool = True) -> RunRecord:
    """Read a run folder; missing, incomplete or garbled folders raise ``MorphError`` saying which file."""
    folder = Path(folder)
    problem = path_problem(folder, "folder")
    if problem:
        raise RunFolderError(f"run folder {folder} {problem}; pass the folder `morph run -o` wrote (it holds "
                             f"{RUN_MARKER})")
    if require_complete and not (folder / RUN_MARKER).is_file() and (folder / "animation.json").is_file():
        raise RunFolderError(_animation_folder_message(folder))
    manifest = {}
    if require_complete:
        if not (folder / RUN_MARKER).is_file():
            raise RunFolderError(f"run folder {folder} is incomplete (no {RUN_MARKER}): the run was interrupted or is "
                             f"still writing; finish it with `morph run --resume -o {folder}`")
        manifest = read_json(folder / RUN_MARKER, "the completion marker")
        if manifest.get("format") != RUN_FORMAT or manifest.get("status") != "complete":
            raise RunFolderError(f"{folder / RUN_MARKER} is not a complete morph run marker "
                             f"(format={manifest.get('format')!r}, status={manifest.get('status')!r})")
        damaged = verify_hashes(folder, manifest)
        if damaged:
            raise RunFolderError(f"run folder {folder}: {damaged} since the run finished; re-create the folder "
                             f"(e.g. `morph edit` from a good copy)")
    path = folder / "coefficients.json"
    name, version, (coefficients, z, lower, upper) = _parse_coefficients(path, read_json(path, "shape"))
    textures, orm = ({tile: read_png(png) for tile, png in _tile_files(folder, kind).items()} for kind in ("albedo", "orm"))
    config = None
    if (folder / "config.yaml").is_file():
        from ..config.text import read_yaml_literal

        try:
            config = read_yaml_literal((folder / "config.yaml").read_text(encoding="utf-8"),
                                       str(folder / "config.yaml"))
        except MorphError:
            raise
        except Exception as exc:  # omegaconf/yaml raise many types for bad files
            raise RunFolderError(f"{folder / 'config.yaml'} is not valid YAML ({exc}); the run folder is damaged") from exc
    lock = read_json(folder / "plugins.lock.json", "") if (folder / "plugins.lock.json").is_file() else None
    return RunRecord(folder=folder, prior_name=name, prior_version=version, coefficients=coefficients, z=z,
                     lower=lower, upper=upper, textures=textures, config=config, lock=lock, manifest=manifest, orm=orm)


def _tile_files(folder: Path, kind: str) -> dict[int, Path]:
    """tile -> ``textures/<kind>.<tile>.png`` of a run folder."""
    files = {}
    for png in sorted((folder / "textures").glob(f"{kind}.*.png")):
        tile = png.name.split(".")[1]
        if tile.isdigit():
            files[int(tile)] = png
    return files


def rebuild_prior(record: RunRecord) -> Any:
    """The run's prior from the registry (``geometry`` section of its config); warns on a version change."""
    from ..config import create_plugin, default_plugin

    section = record.config.get("geometry") if record.config is not None else None
    if section is not None and section.get("name") == record.prior_name:
        prior = create_plugin(record.config, "geometry")
    else:
        prior = default_plugin("geometry", record.prior_name)
    from ..config import recorded_value
    from .wear import dress_for_run

    recorded_wear = (record.manifest or {}).get("wear") if isinstance(record.manifest, dict) else None
    prior = dress_for_run(prior, record.config, str(recorded_value(record.config, "run.prompt", "") or ""),
                          recorded_wear)
    if int(prior.num_coefficients) != record.num_coefficients:
        raise TopologyMismatchError(
            f"run {record.folder} has {record.num_coefficients} coefficients but the installed prior "
            f"{record.prior_name!r} has {prior.num_coefficients}; install the prior version {record.prior_version!r}")
    installed = str(getattr(prior, "version", ""))
    if record.prior_version and installed != record.prior_version:
        warnings.warn(f"run {record.folder} was made with prior {record.prior_name!r} version "
                      f"{record.prior_version}, the installed one is version {installed}: the same coefficients "
                      f"may give a different mesh", stacklevel=2)
    return prior


def verify_hashes(folder: str | Path, manifest: dict) -> str | None:
    """What is wrong with the files ``run.json`` lists (missing, other size, other SHA-256), or None."""
    for name, facts in (manifest.get("files") or {}).items():
        facts = facts if isinstance(facts, dict) else {}
        path = Path(folder) / name
        if not path.is_file():
            return f"{name} is missing"
        if path.stat().st_size != facts.get("bytes"):
            return f"{name} has changed size"
        if "sha256" in facts and file_sha256(path) != facts["sha256"]:
            return f"{name} has changed (its SHA-256 differs from run.json's)"
    return None


def is_complete(folder: str | Path) -> bool:
    """True when ``run.json`` says complete and every file it lists exists with its recorded size and hash.

    A folder left by a killed run never looks done, and neither does one whose files were
    truncated, edited or deleted afterwards.
    """
    marker = Path(folder) / RUN_MARKER
    try:
        manifest = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(manifest, dict) or manifest.get("format") != RUN_FORMAT or manifest.get("status") != "complete":
        return False
    return verify_hashes(folder, manifest) is None


def output_folder(config) -> Path:
    """The folder a run with ``config`` (a resolved DictConfig) writes: ``run.output``, or ``runs/<prompt slug>`` (``runs/reconstruction-<reference>`` without a prompt)."""
    from .resolve import section_config

    run = section_config(config, "run")
    if run.output.strip():
        return Path(run.output)
    text = run.prompt.strip() or f"reconstruction {Path(run.reference).name}"
    slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:60].strip("-")
    return Path("runs") / (slug or "run")
