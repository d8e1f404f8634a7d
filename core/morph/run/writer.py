"""Writing a run folder (:mod:`morph.run.folder` is its format): every output of one shape, each
file written atomically, ``run.json`` last; ``record_file`` refreshes one file's entry afterwards.
"""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from ..arrays import as_numpy
from ..atomic import write_bytes, write_json, write_text, write_torch
from ..digest import file_sha256
from ..errors import ExportError, RunError, TopologyMismatchError
from ..export import encode_png, texture_filename, write_glb, write_obj
from ..export.images import encode_grey_png, to_uint8_rgb
from ..export.shape_keys import component_shape_keys
from ..export.udim import used_tiles
from ..export.usd import write_usd
from ..owned_folder import MARKER_NAME, mark_folder, record_owned_file
from .folder import (COEFFICIENTS_FORMAT, RUN_FOLDER, RUN_FORMAT, RUN_FORMAT_VERSION, RUN_MARKER, component_names,
                     read_json, rest_pose_setting, shape_key_count)
from .wear import export_view, hidden_body_setting, worn_layers

__all__ = ["write_run_outputs", "record_file", "plugins_lock", "diffusion_weight_sources"]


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
    return {"format": COEFFICIENTS_FORMAT, "format_version": 1,
            "prior": {"name": prior_name, "version": str(getattr(prior, "version", ""))},
            "num_coefficients": len(names),
            "coefficients": dict(zip(names, _short(coefficients))),
            "bounds": {n: [a, b] for n, a, b in zip(names, lower, upper)},
            "z": dict(zip(names, _short(z)))}


#: the material textures every tile of a textured run folder holds beside its albedo
MATERIAL_KINDS = ("orm", "roughness", "metalness")


def _material_pngs(prior: Any, verts_world: torch.Tensor, textures: Mapping[int, Any], renderer: Any | None,
                   config: Any | None) -> dict[str, dict[int, bytes]]:
    """kind -> tile -> PNG bytes of the material textures (``orm``, ``roughness``, ``metalness``), at the
    albedo's resolution (``run.texture_resolution``) with the run's gutter (:mod:`morph.render.orm`)."""
    from ..config import default_plugin, recorded_value
    from ..render.bake import GUTTER_TEXELS
    from ..render.occlusion import MAP_RESOLUTION
    from ..render.orm import bake_orm

    resolution = max(to_uint8_rgb(image).shape[0] for image in textures.values())
    padding = int(recorded_value(config, "run.texture_padding", GUTTER_TEXELS)) if config is not None else GUTTER_TEXELS
    # occlusion detail finer than the texture it lands in is lost: small textures (tests, previews) get small maps
    maps = min(MAP_RESOLUTION, max(64, resolution))
    orm = bake_orm(prior, verts_world, resolution, renderer or default_plugin("renderer", "torch"), padding,
                   map_resolution=maps)
    return {"orm": {tile: encode_png(image) for tile, image in orm.items()},
            "roughness": {tile: encode_grey_png(image[..., 1]) for tile, image in orm.items()},
            "metalness": {tile: encode_grey_png(image[..., 2]) for tile, image in orm.items()}}


def write_run_outputs(folder: str | Path, prior: Any, coefficients: Any, z: Any,
                      textures: Mapping[int, Any] | None, field_state_dict: Mapping[str, Any] | None = None,
                      config: Any | None = None, lock: dict | None = None, turntable: Any | None = None,
                      *, prior_name: str | None = None, provenance: dict | None = None,
                      unrecorded: tuple[str, ...] = (), renderer: Any | None = None,
                      materials: Mapping[str, Mapping[int, bytes]] | None = None) -> Path:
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
        renderer: the ``Renderer`` that bakes the material textures (default: ``torch``). With
            ``textures``, every tile also gets ``textures/orm.<tile>.png`` (occlusion baked from this
            shape, roughness and metalness per region of the prior; :mod:`morph.render.orm`) and its
            roughness and metalness as grey PNGs for the MTL; GLB, USD and MTL read them.
        materials: those material PNGs already made for this very shape and rest pose (kind ->
            tile -> PNG bytes, every kind of :data:`MATERIAL_KINDS` for every tile), written as
            they are instead of baked again (``morph swap-texture`` keeps the shape's own).

    ``run.json`` records every file of the folder that a run folder may hold (``RUN_FOLDER``),
    those written here and those written before (``log.jsonl``, ``preview/``, a kept
    ``checkpoint.pt``), with sizes and SHA-256, so :func:`is_complete` notices any of them
    changing afterwards (e.g. a second run appending to ``log.jsonl``), and ``export`` the rest
    pose the files are bound in (``config``'s ``export.rest_pose``: A, the rig's own, or T re-bound,
    :mod:`morph.animation.rest_pose`) and, for a dressed prior, ``hidden_body``.

    The files hold :func:`morph.run.wear.export_view` of ``prior``: with ``export.hidden_body=keep``, a
    dressed prior's body keeps the polygons its layers hide, so ``textures`` (and ``materials``) must be
    baked on that view's topology (a run's are: :func:`morph.run.engine` bakes on it).

    Inputs are checked before anything is written; an existing ``run.json`` is removed first, so
    a failure part-way leaves a folder that is visibly incomplete, never a stale "complete".
    """
    folder = Path(folder)
    prior = export_view(prior, config)  # export.hidden_body=keep: a dressed body with every polygon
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
    from ..animation.asset import asset_at_rest

    rest_pose = rest_pose_setting(config)
    asset = asset_at_rest(prior, coefficients, rest_pose, prior_name)  # export.rest_pose: A as is, T re-bound
    verts_world, joints_world, topology = asset.vertices, asset.joints, asset.topology
    shape_keys = asset.shape_keys(component_shape_keys(prior, shape_key_count(config)))
    # occlusion is baked from the rest mesh the files hold (a T rest opens the armpits), on the prior's device
    rest_mesh = torch.as_tensor(np.asarray(verts_world), dtype=torch.float32, device=prior.bounds[0].device)
    if materials is None or not pngs:
        materials = _material_pngs(prior, rest_mesh, {t: textures[t] for t in pngs}, renderer, config) if pngs else {}
    elif any(set(materials.get(kind, {})) != set(pngs) for kind in MATERIAL_KINDS):
        raise ExportError(f"the material textures given cover tiles "
                          f"{ {kind: sorted(materials.get(kind, {})) for kind in MATERIAL_KINDS} }, not every "
                          f"tile of the albedo ({sorted(pngs)})")

    from .lod_outputs import prepare_lods, write_lods

    # export.lods: every LOD fitted, posed and baked before anything is written (a bad name fails here)
    lods = prepare_lods(prior, coefficients, config, rest_pose, {t: textures[t] for t in pngs} if pngs else None,
                        field_state_dict, renderer, _material_pngs)

    if not (folder / MARKER_NAME).is_file():
        mark_folder(folder, RUN_FOLDER)  # first: the folder is morph's, so --overwrite may replace it
    (folder / RUN_MARKER).unlink(missing_ok=True)
    written = []
    for kind, images in {"albedo": pngs, **materials}.items():
        for tile, png in images.items():
            written.append(write_bytes(folder / "textures" / texture_filename(tile, kind), png))
    pbr_maps = {tile: {"map_Pr": f"textures/{texture_filename(tile, 'roughness')}",
                       "map_Pm": f"textures/{texture_filename(tile, 'metalness')}"} for tile in materials.get("orm", {})}
    written += write_obj(folder / "mesh.obj", verts_world, topology, pbr_maps=pbr_maps or None)
    written.append(write_glb(folder / "mesh.glb", verts_world, topology, pngs or None, joints_world,
                             name=prior_name, shape_keys=shape_keys, orm=materials.get("orm")))
    usd_textures = {tile: f"./textures/{texture_filename(tile)}" for tile in pngs} or None
    usd_orm = {tile: f"./textures/{texture_filename(tile, 'orm')}" for tile in materials.get("orm", {})} or None
    written.append(write_usd(folder / "mesh.usdc", verts_world, topology, usd_textures, joints_world,
                             shape_keys=shape_keys, name=prior_name, orm_for_tile=usd_orm))
    lod_files, lod_entries = write_lods(folder, lods, prior_name)
    written += lod_files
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
    export_facts = {"rest_pose": rest_pose}  # how the files are bound; a dressed body's too: what it holds
    if worn_layers(prior) is not None:
        export_facts["hidden_body"] = hidden_body_setting(config)
    manifest = {"format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "status": "complete",
                "created": datetime.now(timezone.utc).isoformat(timespec="seconds"), "morph_version": __version__,
                "prior": {"name": prior_name, "version": str(getattr(prior, "version", ""))},
                "export": export_facts,
                "files": {name: {"bytes": p.stat().st_size, "sha256": file_sha256(p)}
                          for name, p in sorted(recorded.items())}}
    if worn_layers(prior) is not None:  # geometry.wear as resolved (auto's choice): what a rebuild wears
        manifest["wear"] = worn_layers(prior)
    if lod_entries:
        manifest["lods"] = lod_entries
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
    manifest = read_json(marker, "the completion marker")
    path = folder / relative
    manifest.setdefault("files", {})[Path(relative).as_posix()] = {"bytes": path.stat().st_size,
                                                                   "sha256": file_sha256(path)}
    write_json(marker, manifest)
    record_owned_file(folder, relative)  # morph wrote it, so --overwrite may replace it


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


def plugins_lock(config: Any, weights: dict | None = None) -> dict:
    """What a run depended on: each selected plugin's distribution and version, torch/CUDA, seed.

    ``weights``: which source served each part of the diffusion prior, with file hashes (the
    prior's optional ``weight_sources``, :func:`diffusion_weight_sources`); recorded under
    ``plugins.diffusion.weights`` when given.
    """
    import platform

    from .. import __version__
    from ..config import recorded_value
    from ..config.sections import PLUGIN_SECTIONS

    plugins = {}
    for section, kind in PLUGIN_SECTIONS.items():
        name = config.get(section, {}).get("name") if config is not None else None
        if name:
            plugins[section] = _plugin_entry(kind, str(name))
    if weights and "diffusion" in plugins:
        plugins["diffusion"]["weights"] = weights
    cuda = torch.cuda.is_available()
    return {"format": "morph-plugins-lock", "format_version": 1, "morph": __version__,
            "python": platform.python_version(), "platform": platform.platform(), "numpy": np.__version__,
            "torch": torch.__version__, "cuda": torch.version.cuda,
            "cudnn": torch.backends.cudnn.version() if cuda else None,
            "gpu": torch.cuda.get_device_name(0) if cuda else None,
            "seed": recorded_value(config, "run.seed"),
            "plugins": plugins}



def diffusion_weight_sources(objective: Any) -> dict | None:
    """The run's diffusion prior's record of where each part's weights came from, or None.

    A prior may expose ``weight_sources``: ``{part: {"source", "path", "files": {name: sha256}}}``
    (morph-diffusion's priors do); objectives without a diffusion prior have none.
    """
    sources = getattr(getattr(objective, "diffusion", None), "weight_sources", None)
    return dict(sources) if isinstance(sources, dict) and sources else None
