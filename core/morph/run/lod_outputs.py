"""A run folder's levels of detail (``export.lods``): ``lods/<name>.glb|.usdc|.obj`` beside the main files.

Each LOD (:class:`morph.layers.lod.Lod`) is the run's shape on a proxy topology, in the same rest
pose (``export.rest_pose``) on the same skeleton, written by the same writers as ``mesh.*``. Its
albedo is baked from the run's albedo field (rebuilt from ``appearance`` and ``field.pt``) onto the
proxy's own UVs, the field queried in the MAIN mesh's normalisation (the frame the field was trained
in: ``prior.vertices(coeffs)`` of the run's prior, dressed or not), so each proxy surface point reads
the colour of the body at that point (:func:`morph.render.bake.bake_textures`, ``frame=``). ORM,
roughness and metalness are baked for it as for the main mesh (:func:`morph.run.writer` helpers).

Files: ``lods/<name>.{glb,usdc,obj,mtl}`` and ``lods/textures/<name>.<kind>.<tile>.png``.
:func:`prepare_lods` does every computation before anything is written (the writer's rule: inputs
checked first); :func:`write_lods` writes them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import torch

from ..atomic import write_bytes
from ..export import encode_png, texture_filename, write_glb, write_obj
from ..export.usd import write_usd

__all__ = ["PreparedLod", "prepare_lods", "write_lods", "lod_names", "LODS_FOLDER"]

LODS_FOLDER = "lods"


def lod_names(config: Any | None) -> list[str]:
    """``export.lods`` of a run's config (empty without a config or for configs older than the key)."""
    from ..config import recorded_value

    if config is None:
        return []
    return [str(name) for name in (recorded_value(config, "export.lods", []) or [])]


@dataclass
class PreparedLod:
    """One LOD ready to write: its rest asset and its textures (kind -> tile -> PNG bytes)."""

    name: str
    asset: Any
    pngs: dict[str, dict[int, bytes]] = field(default_factory=dict)


def _albedo_field(config: Any, field_state_dict: Mapping[str, Any], device: torch.device) -> Callable:
    from ..render.part_field import albedo_field_from_state
    from .resolve import section_config

    albedo = albedo_field_from_state(section_config(config, "appearance") if "appearance" in config else None,
                                     field_state_dict)
    return albedo.to(device).eval()  # a per-part field colours a LOD's (unnamed) tiles with the body's part


def prepare_lods(prior: Any, coefficients: torch.Tensor, config: Any | None, rest_pose: str,
                 textures: Mapping[int, Any] | None, field_state_dict: Mapping[str, Any] | None,
                 renderer: Any | None, material_pngs: Callable) -> list[PreparedLod]:
    """Every LOD of ``config``'s ``export.lods`` for ``prior`` at coefficients [K] (module doc).

    ``textures``: the main albedo (its resolution is the LODs'); with ``field_state_dict`` the LODs
    are baked, without either they are written untextured. ``material_pngs(lod, rest_vertices,
    albedo_images, renderer, config)``: the writer's ORM baker.
    """
    names = lod_names(config)
    if not names:
        return []
    from ..animation.asset import asset_at_rest
    from ..config import default_plugin, recorded_value
    from ..export.images import to_uint8_rgb
    from ..layers.lod import build_lods
    from ..render.bake import GUTTER_TEXELS, bake_textures
    from ..render.cameras import normalization

    lods = build_lods(names, prior)
    device = prior.bounds[0].device
    batch = torch.as_tensor(coefficients, dtype=torch.float32).reshape(1, -1).to(device)
    bake = textures is not None and field_state_dict is not None
    prepared = []
    with torch.no_grad():
        if bake:
            albedo = _albedo_field(config, field_state_dict, device)
            main = prior.vertices(batch)[0].detach().float()
            frame = tuple(value.detach() for value in normalization(main))  # the frame the field was trained in
            resolution = max(to_uint8_rgb(image).shape[0] for image in textures.values())
            padding = int(recorded_value(config, "run.texture_padding", GUTTER_TEXELS))
            renderer = renderer or default_plugin("renderer", "torch")
        for lod in lods:
            lod.to(device)
            asset = asset_at_rest(lod, batch[0].cpu(), rest_pose, lod.lod_name)
            pngs: dict[str, dict[int, bytes]] = {}
            if bake:
                at_shape = lod.vertices(batch)[0].detach().float()
                images = bake_textures(lod.topology, at_shape, albedo, resolution, renderer, padding, frame=frame)
                pngs["albedo"] = {tile: encode_png(image) for tile, image in images.items()}
                rest = torch.as_tensor(np.asarray(asset.vertices), dtype=torch.float32, device=device)
                pngs.update(material_pngs(lod, rest, images, renderer, config))
            prepared.append(PreparedLod(lod.lod_name, asset, pngs))
    return prepared


def write_lods(folder: Path, prepared: list[PreparedLod], prior_name: str) -> tuple[list[Path], list[dict]]:
    """Write each prepared LOD under ``folder``/lods; returns (the paths written, ``run.json``'s ``lods`` entries)."""
    written, entries = [], []
    for lod in prepared:
        own: list[Path] = []
        for kind, images in lod.pngs.items():
            for tile, png in images.items():
                own.append(write_bytes(folder / LODS_FOLDER / "textures" / f"{lod.name}.{texture_filename(tile, kind)}",
                                       png))
        textured = lambda kind: {tile: f"textures/{lod.name}.{texture_filename(tile, kind)}"  # noqa: E731
                                 for tile in lod.pngs.get(kind, {})}
        topology, vertices, joints = lod.asset.topology, lod.asset.vertices, lod.asset.joints
        pbr = {tile: {"map_Pr": path, "map_Pm": textured("metalness")[tile]}
               for tile, path in textured("roughness").items()}
        own += write_obj(folder / LODS_FOLDER / f"{lod.name}.obj", vertices, topology,
                         material_for_tile=textured("albedo") or None, pbr_maps=pbr or None)
        name = f"{prior_name}_{lod.name}"
        own.append(write_glb(folder / LODS_FOLDER / f"{lod.name}.glb", vertices, topology,
                             {tile: png for tile, png in lod.pngs.get("albedo", {}).items()} or None, joints,
                             name=name, orm=lod.pngs.get("orm")))
        usd = lambda kind: {tile: f"./{path}" for tile, path in textured(kind).items()} or None  # noqa: E731
        own.append(write_usd(folder / LODS_FOLDER / f"{lod.name}.usdc", vertices, topology, usd("albedo"), joints,
                             name=name, orm_for_tile=usd("orm")))
        written += own
        entries.append({"name": lod.name, "vertices": int(topology.num_vertices),
                        "faces": int(topology.polygon_sizes.numel()),
                        "files": sorted(path.relative_to(folder).as_posix() for path in own)})
    return written, entries
