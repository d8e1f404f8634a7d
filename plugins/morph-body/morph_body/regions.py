"""The body's surface regions: roughness and metalness per polygon, from MPFB2's skin data in anny.

anny ships MakeHuman's MPFB2 material data (CC0) beside its meshes, under ``anny/data/mpfb2/``:

* ``settings/enhanced_settings.default.json``: MPFB2's "enhanced skin" settings per region —
  ``Roughness`` 0.45 for ``body``, ``ears``, ``genitals`` and ``nipple``, 0.35 for ``lips``,
  0.25 for ``fingernails`` and ``toenails``;
* ``settings/eye_settings.default.json``: the eye's ``OuterLayerRoughness`` 0 (the wet cornea);
* ``textures/mpfb_<region>.jpg``: 2048² greyscale masks in the base mesh's UV layout (white =
  inside), which MPFB2's skin shader uses to pick each region's settings: ``mpfb_ears``,
  ``mpfb_fingernails``, ``mpfb_genitals``, ``mpfb_lips``, ``mpfb_aureolae`` (the nipple
  settings) and ``mpfb_toenails``.

The masks are facts about where the regions lie, not textures to copy: each source polygon is
assigned the region whose mask covers most of it (five samples: the UV centroid and half-way to
each corner; at least half covered, else ``skin``), polygons of the eye vertex groups are
``eyes``, and the ORM texture then holds each region's constant (:mod:`morph.render.orm`). No
metalness is set anywhere in MPFB2's skin (its Principled BSDF keeps Metallic 0: skin, nails
and eyes are dielectrics), so every region has metalness 0.

Nothing here imports anny: the data folder is found with ``importlib.util.find_spec``, so the
prior still loads on a machine without anny (it then has no region data and gets morph's default).
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import torch

from morph.types import MaterialRegions, MeshTopology

__all__ = ["REGION_MASKS", "EYE_GROUPS", "mpfb_data_dir", "body_material_regions"]

#: region name (a key of MPFB2's enhanced skin settings) -> its mask in ``textures/``
REGION_MASKS = {"ears": "mpfb_ears.jpg", "fingernails": "mpfb_fingernails.jpg", "genitals": "mpfb_genitals.jpg",
                "lips": "mpfb_lips.jpg", "nipple": "mpfb_aureolae.jpg", "toenails": "mpfb_toenails.jpg"}
#: vertex groups (the prior's, from anny's segmentation) whose polygons take the eye settings
EYE_GROUPS = ("eye.L", "eye.R")
_SETTINGS = "settings/enhanced_settings.default.json"
_EYE_SETTINGS = "settings/eye_settings.default.json"


def mpfb_data_dir() -> Path | None:
    """anny's ``data/mpfb2`` folder, or None when anny (or its data) is not installed."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        return None
    folder = Path(list(spec.submodule_search_locations)[0]) / "data" / "mpfb2"
    return folder if (folder / _SETTINGS).is_file() else None


def _sample_points(topology: MeshTopology) -> np.ndarray:
    """[P, 5, 2] UVs inside each polygon (tile offsets removed): the centroid and half-way to each corner
    (the first four corners; a triangle repeats its centroid)."""
    sizes = topology.polygon_sizes.numpy()
    corners = topology.uvs.numpy()[topology.polygon_uvs.numpy()] % 1.0
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    centroid = np.add.reduceat(corners, starts, axis=0) / sizes[:, None]
    points = np.repeat(centroid[:, None], 5, axis=1)
    for k in range(4):
        has = sizes > k
        points[has, k + 1] = (centroid[has] + corners[starts[has] + k]) / 2
    return points


def _coverage(mask_path: Path, points: np.ndarray) -> np.ndarray:
    """[P] mean of the mask (0..1) at the sample points; row 0 of the image is v = 1."""
    from PIL import Image

    with Image.open(mask_path) as image:
        mask = np.asarray(image.convert("L"), dtype=np.float32) / 255.0
    height, width = mask.shape
    cols = np.clip((points[..., 0] * width).astype(np.int64), 0, width - 1)
    rows = np.clip(((1.0 - points[..., 1]) * height).astype(np.int64), 0, height - 1)
    return mask[rows, cols].mean(axis=1)


def _value(number: float) -> float:
    """MPFB2 stores float32 values as doubles (0.44999998807907104): the decimal it means."""
    return round(float(number), 4)


def body_material_regions(topology: MeshTopology, data: Path | None = None) -> MaterialRegions | None:
    """The body's regions (module docstring) for ``topology``, or None without anny's MPFB2 data."""
    data = data or mpfb_data_dir()
    if data is None:
        return None
    settings = json.loads((data / _SETTINGS).read_text(encoding="utf-8"))
    eyes = json.loads((data / _EYE_SETTINGS).read_text(encoding="utf-8"))
    names = ("skin", *REGION_MASKS, "eyes")
    roughness = (_value(settings["body"]["Roughness"]), *(_value(settings[r]["Roughness"]) for r in REGION_MASKS),
                 _value(eyes["OuterLayerRoughness"]))
    points = _sample_points(topology)
    coverage = np.stack([_coverage(data / "textures" / mask, points) for mask in REGION_MASKS.values()], axis=1)
    region = np.where(coverage.max(axis=1) >= 0.5, coverage.argmax(axis=1) + 1, 0)
    eye_vertices = np.zeros(topology.num_vertices, dtype=bool)
    for group in EYE_GROUPS:
        if group in topology.vertex_groups:
            eye_vertices[topology.vertex_groups[group].numpy()] = True
    corner_is_eye = eye_vertices[topology.polygon_vertices.numpy()]
    starts = np.concatenate([[0], np.cumsum(topology.polygon_sizes.numpy())[:-1]])
    region[np.logical_and.reduceat(corner_is_eye, starts)] = len(names) - 1
    return MaterialRegions(names=names, roughness=roughness, metalness=(0.0,) * len(names),
                           polygon_region=torch.from_numpy(region.astype(np.int64)),
                           source="MPFB2's enhanced skin settings and region masks (anny's data/mpfb2)")
