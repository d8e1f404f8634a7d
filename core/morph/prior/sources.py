"""Where the shapes of a prior come from: a folder of OBJ files or a plugin's sampler.

A geometry plugin class may offer two optional classmethods:

* ``sample_shapes(num_shapes: int, seed: int, progress=None) -> ShapeSet`` — a reproducible
  sample of its shape space with the template's attributes (``morph prior build sampler:NAME``).
  ``Config.num_shapes`` / ``Config.seed``, when present, are the defaults.
* ``fetch(url: str | None, dest: Path | None) -> Path`` — download and unpack the public data
  the plugin reads (``morph prior fetch NAME``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError, InvalidMeshError, PluginError, TopologyMismatchError
from ..io.obj import read_obj, read_obj_vertices
from .polygons import topology_from_polygons
from .progress import ProgressCallback, no_progress
from .shapes import ShapeSet

__all__ = ["SAMPLER_PREFIX", "load_shape_source", "shapes_from_obj_folder", "shapes_from_sampler",
           "fetch_prior"]

SAMPLER_PREFIX = "sampler:"
DEFAULT_NUM_SHAPES = 236  # the size of the thesis' dataset


def _obj_files(folder: Path) -> list[Path]:
    if not folder.is_dir():
        raise ConfigError(f"prior source {folder} is not a folder; pass a folder of OBJ files "
                          f"or {SAMPLER_PREFIX}<geometry plugin>")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".obj" and p.is_file())
    if not files:
        raise InvalidMeshError(f"no .obj files in {folder}; put one OBJ per shape there "
                               f"(all of one topology)")
    return files


def shapes_from_obj_folder(folder: str | Path, progress: ProgressCallback = no_progress) -> ShapeSet:
    """Every ``*.obj`` in ``folder`` (sorted by name); the first is the template.

    The template gives polygons, UVs (required) and groups (``g``/``o`` -> vertex groups); the
    others contribute vertex positions and must have the template's vertex and face counts.
    Positions are taken as written: world frame, z-up, metres, facing −y.
    """
    folder = Path(folder)
    files = _obj_files(folder)
    template = read_obj(files[0])
    if template.polygon_uvs is None:
        raise InvalidMeshError(f"template {files[0]} has no UVs ('vt' and f v/vt corners); "
                               f"UV-unwrap it first: morph bakes textures into the template's UVs")
    face_lines = _face_line_count(files[0])
    stage = f"reading {len(files)} OBJ files"
    vertices = np.empty((len(files), template.num_vertices, 3))
    vertices[0] = template.vertices
    progress(stage, 1, len(files))
    for index, path in enumerate(files[1:], start=1):
        positions = read_obj_vertices(path)
        if positions.shape[0] != template.num_vertices:
            raise TopologyMismatchError(
                f"{path.name} has {positions.shape[0]} vertices but the template {files[0].name} has "
                f"{template.num_vertices}; every shape of a prior must share one topology")
        faces = _face_line_count(path)
        if faces != face_lines:
            raise TopologyMismatchError(
                f"{path.name} has {faces} faces but the template {files[0].name} has {face_lines}; "
                f"every shape of a prior must share one topology")
        vertices[index] = positions
        progress(stage, index + 1, len(files))
    topology = topology_from_polygons(
        torch.from_numpy(template.polygon_sizes), torch.from_numpy(template.polygon_vertices),
        torch.from_numpy(template.uvs), torch.from_numpy(template.polygon_uvs), template.num_vertices,
        vertex_groups={name: torch.from_numpy(v) for name, v in template.groups.items()})
    return ShapeSet(vertices=torch.from_numpy(vertices), topology=topology,
                    names=tuple(p.name for p in files),
                    metadata={"source": str(folder.resolve()), "sampler": None, "seed": None,
                              "template": files[0].name, "ngons_split": template.ngons_split})


def _face_line_count(path: Path) -> int:
    with open(path, "rb") as handle:
        return sum(1 for line in handle if line.startswith(b"f "))


def _geometry_class(name: str) -> type:
    from ..registry import get_plugin_class

    return get_plugin_class("geometry", name)


def shapes_from_sampler(name: str, num_shapes: int | None = None, seed: int | None = None,
                        progress: ProgressCallback = no_progress) -> ShapeSet:
    """Sample ``num_shapes`` shapes from the geometry plugin ``name`` (defaults from its Config)."""
    cls = _geometry_class(name)
    sampler = getattr(cls, "sample_shapes", None)
    if sampler is None:
        raise PluginError(f"geometry plugin {name!r} has no sampler (a classmethod "
                          f"sample_shapes(num_shapes, seed)); build from a folder of OBJ files instead")
    config = getattr(cls, "Config", None)
    defaults = {f.name: f.default for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) else {}
    num_shapes = int(num_shapes if num_shapes is not None else defaults.get("num_shapes", DEFAULT_NUM_SHAPES))
    seed = int(seed if seed is not None else defaults.get("seed", 0))
    if num_shapes < 2:
        raise ConfigError(f"--num-shapes must be at least 2, got {num_shapes}")
    shapes = sampler(num_shapes, seed, progress=progress)
    shapes.metadata.setdefault("sampler", name)
    shapes.metadata.setdefault("seed", seed)
    return shapes


def load_shape_source(source: str, num_shapes: int | None = None, seed: int | None = None,
                      progress: ProgressCallback = no_progress) -> ShapeSet:
    """``sampler:NAME`` -> :func:`shapes_from_sampler`; anything else is an OBJ folder."""
    if source.startswith(SAMPLER_PREFIX):
        return shapes_from_sampler(source[len(SAMPLER_PREFIX):], num_shapes, seed, progress)
    if num_shapes is not None or seed is not None:
        raise ConfigError("--num-shapes and --seed apply to sampler sources only "
                          f"({SAMPLER_PREFIX}NAME), not to the OBJ folder {source}")
    return shapes_from_obj_folder(source, progress)


def fetch_prior(name: str, url: str | None = None, dest: str | Path | None = None) -> Path:
    """``morph prior fetch NAME``: call the plugin's ``fetch(url, dest)``; returns where the data is."""
    cls = _geometry_class(name)
    fetch = getattr(cls, "fetch", None)
    if fetch is None:
        raise PluginError(f"geometry plugin {name!r} has nothing to fetch (no fetch classmethod); "
                          f"its data ships with the package or is built on first use")
    return Path(fetch(url, Path(dest) if dest is not None else None))
