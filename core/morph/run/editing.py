"""Working on finished runs (thesis §5.4): set coefficients by name, swap textures, render a turntable.

Every output of a prior shares its UV layout, so textures survive a shape edit and move between
runs of the same prior. Both operations rebuild the prior from the registry, write a complete
new run folder under a temporary name and move it into place (``atomic_directory``), so a
failure never leaves a half-written output.

* ``edit_run``: new coefficients (``pc1``…``pcK``), clamped into the prior's box with a warning
  that names the value and the bound → new mesh, skeleton refitted through ``prior.joints``,
  textures and field kept, new OBJ/GLB/coefficients.
* ``swap_texture``: run A's shape with run B's textures (and B's field); both must come from
  the same prior.

* ``render_run``: the turntable contact sheet of a run (front, left, back, right; albedo·shading
  above, shading alone below) through ``morph.render.turntable_sheet``.

``edit_run`` and ``swap_texture`` do not render (that needs a renderer): ``render_run`` on the
new folder draws its ``turntable.png``.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import torch

from ..atomic import atomic_directory
from ..errors import ConfigError, MorphError, TopologyMismatchError
from ..export.udim import used_tiles
from ..prior import box_inverse
from .outputs import RunRecord, load_run, rebuild_prior, record_file, write_run_outputs

__all__ = ["edit_run", "swap_texture", "render_run", "parse_set_values", "EditResult", "CoefficientChange"]

_NAME = re.compile(r"^pc(\d+)$")


def parse_set_values(items: list[str]) -> dict[str, float]:
    """``["pc1=-1.64", "pc2=2.99"]`` -> ``{"pc1": -1.64, "pc2": 2.99}`` (the ``--set`` syntax)."""
    values = {}
    for item in items:
        name, sep, raw = item.partition("=")
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not sep or not math.isfinite(value):
            raise ConfigError(f"--set {item!r} is not NAME=NUMBER (e.g. --set pc1=-1.64)")
        values[name.strip()] = value
    return values


@dataclass
class CoefficientChange:
    name: str
    before: float
    requested: float
    after: float  # ``requested`` clamped into [lower, upper]

    @property
    def clamped(self) -> bool:
        return self.after != self.requested


@dataclass
class EditResult:
    folder: Path
    changes: list[CoefficientChange] = field(default_factory=list)


def _index(name: str, count: int) -> int:
    match = _NAME.match(name)
    if match is None or not 1 <= int(match.group(1)) <= count:
        raise ConfigError(f"unknown coefficient {name!r}; this prior's coefficients are pc1..pc{count}")
    return int(match.group(1)) - 1


def _load(run: str | Path | RunRecord) -> RunRecord:
    return run if isinstance(run, RunRecord) else load_run(run)


def _field_state(record: RunRecord) -> dict | None:
    if record.field_path is None:
        return None
    try:
        return torch.load(record.field_path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for damaged pickles
        raise MorphError(f"{record.field_path} is not a readable field state ({exc}); the run folder is damaged") from exc


def _clip_box(record: RunRecord) -> bool:
    optim = record.config.get("optim") if record.config is not None else None
    return bool(optim.get("clip_box", True)) if optim is not None else True


def edit_run(run: str | Path | RunRecord, set_values: Mapping[str, float], output: str | Path,
             overwrite: bool = False) -> EditResult:
    """Write run ``run`` with coefficients ``set_values`` (``{"pc1": -1.64}``) changed to ``output``."""
    record = _load(run)
    if not set_values:
        raise ConfigError("nothing to edit: give at least one --set pcN=VALUE")
    prior = rebuild_prior(record)
    lower, upper = (bound.detach().cpu().float() for bound in prior.bounds)
    coefficients = record.coefficients.clone()
    changes = []
    for name, requested in set_values.items():
        k = _index(name, record.num_coefficients)
        requested = float(requested)
        if not math.isfinite(requested):
            raise ConfigError(f"{name}={requested} is not a finite number")
        after = min(max(requested, float(lower[k])), float(upper[k]))
        if after != requested:
            side = "lower" if requested < after else "upper"
            warnings.warn(f"{name}={requested:g} is outside the prior's box [{float(lower[k]):g}, "
                          f"{float(upper[k]):g}]; clamped to the {side} bound {after:g}", stacklevel=2)
        changes.append(CoefficientChange(name, float(coefficients[k]), requested, after))
        coefficients[k] = after
    z = box_inverse(coefficients, lower, upper, clip=_clip_box(record))
    provenance = {"edit": {"from": str(record.folder), "set": {c.name: c.after for c in changes}}}
    field_state = _field_state(record)
    with atomic_directory(output, overwrite=overwrite) as tmp:
        write_run_outputs(tmp, prior, coefficients, z, record.textures, field_state, record.config, record.lock,
                          prior_name=record.prior_name, provenance=provenance)
    return EditResult(Path(output), changes)


def swap_texture(a: str | Path | RunRecord, b: str | Path | RunRecord, output: str | Path,
                 overwrite: bool = False) -> Path:
    """Write run A's shape with run B's textures (and albedo field) to ``output``; same prior required."""
    shape, look = _load(a), _load(b)
    if shape.prior_name != look.prior_name:
        raise TopologyMismatchError(
            f"cannot put the textures of {look.folder} (prior {look.prior_name!r}) on {shape.folder} (prior "
            f"{shape.prior_name!r}): a texture swap needs two runs of the same prior, whose UV layouts match")
    if shape.prior_version != look.prior_version:
        warnings.warn(f"{shape.folder} and {look.folder} were made with different versions of prior "
                      f"{shape.prior_name!r} ({shape.prior_version} vs {look.prior_version}); the UV layout is "
                      f"assumed unchanged", stacklevel=2)
    prior = rebuild_prior(shape)
    missing = [tile for tile in used_tiles(prior.topology) if tile not in look.textures]
    if missing:
        raise MorphError(f"{look.folder} has no textures for UDIM tiles {missing} that prior "
                         f"{shape.prior_name!r} uses; is textures/ complete?")
    provenance = {"swap_texture": {"shape_from": str(shape.folder), "textures_from": str(look.folder)}}
    field_state = _field_state(look)
    with atomic_directory(output, overwrite=overwrite) as tmp:
        write_run_outputs(tmp, prior, shape.coefficients, shape.z, look.textures, field_state, shape.config,
                          shape.lock, prior_name=shape.prior_name, provenance=provenance)
    return Path(output)


def _renderer(record: RunRecord, name: str | None):
    """The renderer plugin ``name``, else the run's, else ``torch``, with the run's settings when they apply."""
    from ..config import plugin_config
    from ..registry import get_plugin_class

    section = record.config.get("renderer") if record.config is not None else None
    name = name or (section.get("name") if section is not None else None) or "torch"
    cls = get_plugin_class("renderer", name)
    if section is not None and section.get("name") == name:
        return cls(plugin_config(record.config, "renderer"))
    return cls(cls.Config())


def render_run(run: str | Path | RunRecord, output: str | Path | None = None, renderer: str | None = None,
               size: int | None = None) -> Path:
    """Render a run's turntable sheet (4·size × 2·size PNG) to ``output`` (default ``RUN/turntable.png``).

    ``size``: side of each view; default the run's ``run.turntable_resolution``, else 256.
    Writing into the run folder updates its ``run.json`` so the folder stays complete.
    """
    from ..export import write_png
    from ..render.views import TextureAlbedo
    from ..render.turntable import turntable_sheet

    record = _load(run)
    prior = rebuild_prior(record)
    if size is None:
        section = record.config.get("run") if record.config is not None else None
        size = int(section.get("turntable_resolution", 256)) if section is not None else 256
    if size < 8:
        raise ConfigError(f"turntable size {size} is too small; use at least 8 pixels per view")
    with torch.no_grad():
        verts_world = prior.vertices(record.coefficients[None].to(prior.bounds[0].device))[0]
    albedo = TextureAlbedo.from_topology(prior.topology, record.textures) if record.textures else None
    sheet = turntable_sheet(verts_world, prior.topology, _renderer(record, renderer), albedo, size)
    output = Path(output) if output is not None else record.folder / "turntable.png"
    write_png(output, sheet)
    if output.resolve().parent == record.folder.resolve():
        record_file(record.folder, output.name)
    return output
