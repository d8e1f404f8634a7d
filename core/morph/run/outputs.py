"""The run folder: every output of a run, each file written atomically, ``run.json`` last.

Layout (docs/architecture.md; the README lists every file)::

    mesh.obj, mesh.mtl          source polygons (quads kept), UDIM UVs, one material per tile
    textures/albedo.<UDIM>.png  baked albedo, one PNG per tile
    mesh.glb                    triangulated, skinned (joints for this shape), morph targets
    mesh.usdc                   USD: source polygons, UDIM GeomSubsets + UsdPreviewSurface,
                                UsdSkel skeleton for this shape and blend shapes
                                (``run.export_shape_keys`` = N adds pc1..pcN to GLB and USD)
    coefficients.json           prior name + version, K, σ(z) per component (pc1..pcK), bounds, z
    field.pt                    albedo field state_dict (textures can be re-baked)
    config.yaml                 the fully resolved configuration
    plugins.lock.json           plugin names, distributions, versions, torch/CUDA, seed
    turntable.png               front/left/back/right contact sheet
    run.json                    written last: status "complete", the file list with sizes and
                                SHA-256 — a folder without it is incomplete (interrupted or
                                still being written)

``load_run`` reads a folder back (``RunRecord``) and ``rebuild_prior`` constructs its prior
through the registry from ``coefficients.json``'s prior name and ``config.yaml``'s geometry
section; a prior whose version differs from the recorded one gives a warning, because the same
coefficients may then give a different mesh.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from ..atomic import write_bytes, write_json, write_text, write_torch
from ..digest import file_sha256
from ..errors import ExportError, MorphError, RunError, RunFolderError, TopologyMismatchError
from ..export import encode_png, read_png, texture_filename, write_glb, write_obj
from ..export.shape_keys import component_shape_keys
from ..export.udim import as_numpy, used_tiles
from ..export.usd import write_usd
from ..owned_folder import MARKER_NAME, FolderKind, mark_folder, record_owned_file

__all__ = ["write_run_outputs", "shape_key_count", "load_run", "rebuild_prior", "RunRecord", "plugins_lock", "prior_joints", "record_file",
           "component_names", "is_complete", "verify_hashes", "RUN_MARKER", "RUN_FORMAT", "RUN_FORMAT_VERSION",
           "RUN_FOLDER"]

RUN_MARKER = "run.json"
RUN_FORMAT = "morph-run"
RUN_FORMAT_VERSION = 1
_COEFFICIENTS_FORMAT = "morph-coefficients"

#: every file a run (or ``morph edit`` / ``swap-texture``) writes; ``--overwrite`` deletes nothing else
RUN_FOLDER = FolderKind(
    "run", ("mesh.obj", "mesh.mtl", "mesh.glb", "mesh.usdc", "textures/albedo.*.png", "preview/step_*.png",
            "coefficients.json", "field.pt", "config.yaml", "plugins.lock.json", "turntable.png", RUN_MARKER,
            "log.jsonl", "checkpoint.pt"),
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


def _vector(values: Any, count: int, what: str) -> torch.Tensor:
    vector = torch.as_tensor(as_numpy(values, np.float64), dtype=torch.float32).reshape(-1)
    if vector.numel() != count:
        raise TopologyMismatchError(f"{what} has {vector.numel()} values; the prior has {count} components")
    if not torch.isfinite(vector).all():
        raise RunError(f"{what} has non-finite values (NaN or inf); refusing to write a broken run folder")
    return vector


def _short(values: Any) -> list[float]:
    """float32 values as the shortest decimals that read back to the same float32 (0.3, not 0.30000001)."""
    return [float(str(np.float32(v))) for v in as_numpy(values, np.float32).reshape(-1)]


def _coefficients_document(prior_name: str, prior: Any, coefficients: torch.Tensor, z: torch.Tensor) -> dict:
    names = component_names(len(coefficients))
    lower, upper = (_short(b) for b in prior.bounds)
    return {"format": _COEFFICIENTS_FORMAT, "format_version": 1,
            "prior": {"name": prior_name, "version": str(getattr(prior, "version", ""))},
            "num_coefficients": len(names),
            "coefficients": dict(zip(names, _short(coefficients))),
            "bounds": {n: [a, b] for n, a, b in zip(names, lower, upper)},
            "z": dict(zip(names, _short(z)))}


def shape_key_count(config: Any | None) -> int:
    """``run.export_shape_keys`` of a run's config (0 without a config, or for configs older than the key)."""
    from ..config import recorded_value

    return int(recorded_value(config, "run.export_shape_keys", 0))


def write_run_outputs(folder: str | Path, prior: Any, coefficients: Any, z: Any,
                      textures: Mapping[int, Any] | None, field_state_dict: Mapping[str, Any] | None = None,
                      config: Any | None = None, lock: dict | None = None, turntable: Any | None = None,
                      *, prior_name: str | None = None, provenance: dict | None = None,
                      unrecorded: tuple[str, ...] = ()) -> Path:
    """Write every output of one shape of ``prior`` into ``folder``; ``run.json`` goes last.

    Args:
        prior: the GeometricPrior (rigged priors also get a skeleton in the GLB).
        coefficients: [K] bounded coefficients σ(z); z: [K] latents.
        textures: tile -> uint8 [H, W, 3] (or float in [0, 1]) baked albedo, row 0 = tile top.
        field_state_dict: albedo field state (``field.pt``), or None.
        config: resolved DictConfig (``config.yaml``), or None.
        lock: ``plugins_lock(config)`` (``plugins.lock.json``), or None.
        turntable: PIL image (``turntable.png``), or None.
        prior_name: registry name of the prior; default ``config.geometry.name`` or ``prior.name``.
        provenance: extra facts for ``run.json`` (e.g. what an edit started from).
        unrecorded: files of the folder left out of ``run.json`` because the caller deletes them
            next (a run's ``checkpoint.pt`` unless ``run.keep_checkpoint``).

    ``run.json`` records every file of the folder that a run folder may hold (``RUN_FOLDER``),
    those written here and those written before (``log.jsonl``, ``preview/``, a kept
    ``checkpoint.pt``), with sizes and SHA-256, so :func:`is_complete` notices any of them
    changing afterwards (e.g. a second run appending to ``log.jsonl``).

    Inputs are checked before anything is written; an existing ``run.json`` is removed first, so
    a failure part-way leaves a folder that is visibly incomplete, never a stale "complete".
    """
    folder = Path(folder)
    topology = prior.topology
    count = int(prior.num_coefficients)
    coefficients, z = _vector(coefficients, count, "coefficients"), _vector(z, count, "z")
    if prior_name is None:
        selected = config.get("geometry", {}).get("name") if config is not None else None
        prior_name = str(selected or prior.name)
    tiles = used_tiles(topology)
    pngs = {}
    if textures is not None:
        missing = [tile for tile in tiles if tile not in textures]
        if missing:
            raise ExportError(f"no baked texture for UDIM tiles {missing}; the prior uses tiles {tiles}")
        pngs = {tile: encode_png(textures[tile]) for tile in tiles}
    device = prior.bounds[0].device
    with torch.no_grad():
        verts_world = prior.vertices(coefficients[None].to(device))[0]
    joints_world = prior_joints(prior, coefficients.to(device))
    shape_keys = component_shape_keys(prior, shape_key_count(config))

    if not (folder / MARKER_NAME).is_file():
        mark_folder(folder, RUN_FOLDER)  # first: the folder is morph's, so --overwrite may replace it
    (folder / RUN_MARKER).unlink(missing_ok=True)
    written = []
    for tile, png in pngs.items():
        written.append(write_bytes(folder / "textures" / texture_filename(tile), png))
    written += write_obj(folder / "mesh.obj", verts_world, topology)
    written.append(write_glb(folder / "mesh.glb", verts_world, topology, pngs or None, joints_world,
                             name=prior_name, shape_keys=shape_keys))
    usd_textures = {tile: f"./textures/{texture_filename(tile)}" for tile in pngs} or None
    written.append(write_usd(folder / "mesh.usdc", verts_world, topology, usd_textures, joints_world,
                             shape_keys=shape_keys, name=prior_name))
    written.append(write_json(folder / "coefficients.json", _coefficients_document(prior_name, prior, coefficients, z)))
    if field_state_dict is not None:
        field_bytes = sum(v.numel() * v.element_size() for v in field_state_dict.values() if torch.is_tensor(v))
        written.append(write_torch(folder / "field.pt", dict(field_state_dict), expected_bytes=field_bytes + (1 << 16)))
    if config is not None:
        from ..config import to_yaml

        written.append(write_text(folder / "config.yaml", to_yaml(config)))
    if lock is not None:
        written.append(write_json(folder / "plugins.lock.json", lock))
    if turntable is not None:
        written.append(write_bytes(folder / "turntable.png", encode_png(turntable)))
    from .. import __version__

    recorded = {p.relative_to(folder).as_posix(): p for p in written}
    for relative in _run_files(folder):
        if relative not in unrecorded:
            recorded.setdefault(relative, folder / relative)
    manifest = {"format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "status": "complete",
                "created": datetime.now(timezone.utc).isoformat(timespec="seconds"), "morph_version": __version__,
                "prior": {"name": prior_name, "version": str(getattr(prior, "version", ""))},
                "files": {name: {"bytes": p.stat().st_size, "sha256": file_sha256(p)}
                          for name, p in sorted(recorded.items())}}
    if provenance:
        manifest["provenance"] = provenance
    write_json(folder / RUN_MARKER, manifest)
    return folder


def _run_files(folder: Path) -> list[str]:
    """Every file under ``folder`` (relative POSIX paths) that a run folder holds, but ``run.json``."""
    from ..owned_folder import kind_holds

    found = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder).as_posix()
        if (path.is_file() and not path.is_symlink() and relative != RUN_MARKER and not path.name.startswith(".")
                and kind_holds(RUN_FOLDER, relative)):
            found.append(relative)
    return found


def record_file(folder: str | Path, relative: str) -> None:
    """Add (or refresh) one file in a complete folder's ``run.json`` after it was (re)written.

    Without it a re-rendered ``turntable.png`` would no longer match the recorded size and the
    folder would read as damaged. Folders without a marker are left alone (still incomplete).
    """
    folder = Path(folder)
    marker = folder / RUN_MARKER
    if not marker.is_file():
        return
    manifest = _read_json(marker, "the completion marker")
    path = folder / relative
    manifest.setdefault("files", {})[Path(relative).as_posix()] = {"bytes": path.stat().st_size,
                                                                   "sha256": file_sha256(path)}
    write_json(marker, manifest)
    record_owned_file(folder, relative)  # morph wrote it, so --overwrite may replace it


@dataclass
class RunRecord:
    """A run folder read back. coefficients, z, lower, upper: [K] float32; textures: tile -> uint8 [H, W, 3]."""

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


def _read_json(path: Path, what: str) -> dict:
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


def load_run(folder: str | Path, require_complete: bool = True) -> RunRecord:
    """Read a run folder; missing, incomplete or garbled folders raise ``MorphError`` saying which file."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunFolderError(f"run folder {folder} does not exist")
    manifest = {}
    if require_complete:
        if not (folder / RUN_MARKER).is_file():
            raise RunFolderError(f"run folder {folder} is incomplete (no {RUN_MARKER}): the run was interrupted or is "
                             f"still writing; finish it with `morph run --resume -o {folder}`")
        manifest = _read_json(folder / RUN_MARKER, "the completion marker")
        if manifest.get("format") != RUN_FORMAT or manifest.get("status") != "complete":
            raise RunFolderError(f"{folder / RUN_MARKER} is not a complete morph run marker "
                             f"(format={manifest.get('format')!r}, status={manifest.get('status')!r})")
        damaged = verify_hashes(folder, manifest)
        if damaged:
            raise RunFolderError(f"run folder {folder}: {damaged} since the run finished; re-create the folder "
                             f"(e.g. `morph edit` from a good copy)")
    path = folder / "coefficients.json"
    name, version, (coefficients, z, lower, upper) = _parse_coefficients(path, _read_json(path, "shape"))
    textures = {}
    for png in sorted((folder / "textures").glob("albedo.*.png")):
        tile = png.name.split(".")[1]
        if tile.isdigit():
            textures[int(tile)] = read_png(png)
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
    lock = _read_json(folder / "plugins.lock.json", "") if (folder / "plugins.lock.json").is_file() else None
    return RunRecord(folder=folder, prior_name=name, prior_version=version, coefficients=coefficients, z=z,
                     lower=lower, upper=upper, textures=textures, config=config, lock=lock, manifest=manifest)


def rebuild_prior(record: RunRecord) -> Any:
    """The run's prior from the registry (``geometry`` section of its config); warns on a version change."""
    from ..config import create_plugin, default_plugin

    section = record.config.get("geometry") if record.config is not None else None
    if section is not None and section.get("name") == record.prior_name:
        prior = create_plugin(record.config, "geometry")
    else:
        prior = default_plugin("geometry", record.prior_name)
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


def _plugin_entry(kind: str, name: str) -> dict:
    from ..errors import PluginError
    from ..registry import list_plugins

    try:
        infos = {info.name: info for info in list_plugins(kind)}
    except PluginError as exc:
        return {"name": name, "error": str(exc)}
    info = infos.get(name)
    if info is None:
        return {"name": name, "error": "not installed"}
    return {"name": name, "distribution": info.distribution, "version": info.version, "target": info.target}


def plugins_lock(config: Any) -> dict:
    """What a run depended on: each selected plugin's distribution and version, torch/CUDA, seed."""
    import platform

    from .. import __version__
    from ..config import recorded_value
    from ..config.schema import PLUGIN_SECTIONS

    plugins = {}
    for section, kind in PLUGIN_SECTIONS.items():
        name = config.get(section, {}).get("name") if config is not None else None
        if name:
            plugins[section] = _plugin_entry(kind, str(name))
    cuda = torch.cuda.is_available()
    return {"format": "morph-plugins-lock", "format_version": 1, "morph": __version__,
            "python": platform.python_version(), "platform": platform.platform(), "numpy": np.__version__,
            "torch": torch.__version__, "cuda": torch.version.cuda,
            "cudnn": torch.backends.cudnn.version() if cuda else None,
            "gpu": torch.cuda.get_device_name(0) if cuda else None,
            "seed": recorded_value(config, "run.seed"),
            "plugins": plugins}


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
