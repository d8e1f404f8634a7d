"""Working on finished runs (thesis §5.4): set coefficients by name, swap textures, render a turntable.

Every output of a prior shares its UV layout, so textures survive a shape edit and move between
runs of the same prior. Both operations rebuild the prior from the registry, write a complete
new run folder under a temporary name and move it into place (``atomic_directory``), so a
failure never leaves a half-written output.

* ``edit_run``: new coefficients (``pc1``…``pcK``), clamped into the prior's box with a warning
  that names the value and the bound → new mesh, skeleton refitted through ``prior.joints``,
  textures and field kept, new OBJ/GLB/coefficients; the ORM texture is baked again (the
  occlusion follows the new shape).
* ``swap_texture``: run A's shape with run B's textures (and B's field); both must come from
  the same prior. The ORM textures are A's own (occlusion follows the shape, roughness and
  metalness the prior's regions: neither changes), copied rather than baked again. With
  ``parts`` only the named parts' tiles take B's albedo (matched by part name,
  :mod:`.texture_parts`), every other tile keeps A's, and the field written is B's only when the
  body (the parts holding the prior's own tiles) is swapped.

* ``render_run``: the turntable contact sheet of a run (front, left, back, right; albedo·shading
  above, shading alone below) through ``morph.render.turntable_sheet``.

``edit_run`` and ``swap_texture`` draw the new folder's ``turntable.png`` with the run's renderer
(else ``torch``), as a run does.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import torch

from ..config import recorded_value
from ..config.fields import MAX_IMAGE_SIDE
from ..errors import ConfigError, RunFolderError, TopologyMismatchError
from ..export.udim import used_tiles
from ..owned_folder import replace_folder
from ..prior import box_inverse
from .folder import RUN_FOLDER, RunRecord, load_run, rebuild_prior
from ..render.part_field import swap_part_states
from .texture_parts import swap_tiles
from .wear import export_view
from .writer import record_file, write_run_outputs

__all__ = ["edit_run", "run_renderer", "swap_texture", "render_run", "parse_set_values", "EditResult", "CoefficientChange",
           "MAX_TURNTABLE_SIZE", "check_turntable_size"]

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
        raise RunFolderError(f"{record.field_path} is not a readable field state ({exc}); the run folder is damaged") from exc


def _clip_box(record: RunRecord) -> bool:
    return bool(recorded_value(record.config, "optim.clip_box", True))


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
    with replace_folder(output, RUN_FOLDER, overwrite=overwrite) as tmp:
        sheet = _turntable(record, prior, coefficients, record.textures)
        write_run_outputs(tmp, prior, coefficients, z, record.textures, field_state, record.config, record.lock,
                          sheet, prior_name=record.prior_name, provenance=provenance,
                          renderer=run_renderer(record, None))
    return EditResult(Path(output), changes)


def swap_texture(a: str | Path | RunRecord, b: str | Path | RunRecord, output: str | Path,
                 overwrite: bool = False, parts: Sequence[str] | None = None) -> Path:
    """Write run A's shape with run B's textures to ``output``; same prior required.

    ``parts`` None: every albedo texture is B's, and so is the albedo field (``field.pt``); B must
    have a texture for every tile A uses. ``parts`` (names of ``tile_names``: the prior's own name
    for the body, an asset's name for a worn layer): each named part's tiles take B's texture of
    the part B's prior names the same (by name, not tile number: :mod:`.texture_parts`), every
    other tile keeps A's. The field written (``morph edit`` keeps it, ``export.lods`` bakes the
    bare body's LOD albedo from it): with a field per part (``appearance.per_part``), A's with B's fields of
    the swapped parts; with one field, B's when the swapped parts include the body, else A's.
    The ORM, roughness and metalness textures are A's own, per tile, either way. ``run.json``
    records ``provenance.swap_texture``: ``shape_from``, ``textures_from`` and ``parts`` (when given).

    A part that either run lacks is a ``ConfigError`` naming that run's parts; every error comes
    before anything is written.
    """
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
    provenance = {"swap_texture": {"shape_from": str(shape.folder), "textures_from": str(look.folder)}}
    if parts is None:
        _warn_other_outfit(shape, look)
        textures, field_from = _all_textures(prior, shape, look), look
    else:
        # the parts of the files each run holds (export.hidden_body=keep: a body tile its layers hide all of, too)
        swap = swap_tiles(export_view(prior, shape.config), export_view(rebuild_prior(look), look.config), parts,
                          shape.folder, look.folder)
        textures, field_from = _part_textures(prior, swap.tiles, shape, look), look if swap.body_swapped else shape
        provenance["swap_texture"]["parts"] = list(swap.parts)
    field_state = _field_state(field_from)
    if parts is not None and field_state is not None:  # a field per part: B's fields of the swapped parts, A's others
        field_state = swap_part_states(_field_state(shape), _field_state(look), swap.parts) or field_state
    materials = _material_files(shape.folder, textures)  # A's shape, so A's ORM
    with replace_folder(output, RUN_FOLDER, overwrite=overwrite) as tmp:
        sheet = _turntable(shape, prior, shape.coefficients, textures)
        write_run_outputs(tmp, prior, shape.coefficients, shape.z, textures, field_state, shape.config,
                          shape.lock, sheet, prior_name=shape.prior_name, provenance=provenance,
                          renderer=run_renderer(shape, None), materials=materials)
    return Path(output)


def _warn_other_outfit(shape: RunRecord, look: RunRecord) -> None:
    """A whole swap goes by tile number; two runs wearing other layers may hold other parts in one tile."""
    worn = [(record.manifest or {}).get("wear") or [] for record in (shape, look)]
    if worn[0] != worn[1]:
        warnings.warn(f"{shape.folder} wears {worn[0]} and {look.folder} wears {worn[1]}: a whole texture swap "
                      f"goes by UDIM tile, so a tile may take another layer's texture; name the parts to swap "
                      f"(--part) to match them by name", stacklevel=3)


def _all_textures(prior, shape: RunRecord, look: RunRecord) -> dict[int, object]:
    """B's texture for every tile A's files use (a whole swap)."""
    missing = [tile for tile in _file_tiles(prior, shape) if tile not in look.textures]
    if missing:
        raise RunFolderError(f"{look.folder} has no textures for UDIM tiles {missing} that prior "
                             f"{shape.prior_name!r} uses in {shape.folder}'s files; is textures/ complete? (a run "
                             f"with export.hidden_body=keep also needs the tiles of the body its layers hide)")
    return look.textures


def _part_textures(prior, tiles: Mapping[int, int], shape: RunRecord, look: RunRecord) -> dict[int, object]:
    """A's texture for every tile A's prior uses, those of ``tiles`` (A's tile -> B's) replaced by B's."""
    for record, needed in ((look, sorted(tiles.values())),
                           (shape, [tile for tile in _file_tiles(prior, shape) if tile not in tiles])):
        missing = [tile for tile in needed if tile not in record.textures]
        if missing:
            raise RunFolderError(f"{record.folder} has no textures for its UDIM tiles {missing}; is textures/ "
                                 f"complete?")
    return {tile: look.textures[tiles[tile]] if tile in tiles else shape.textures[tile]
            for tile in _file_tiles(prior, shape)}


def _file_tiles(prior, record: RunRecord) -> list[int]:
    """The UDIM tiles ``record``'s files hold (``export.hidden_body=keep``: a body tile its layers hide all of, too)."""
    return used_tiles(export_view(prior, record.config).topology)


def _material_files(folder: Path, textures: Mapping[int, object]) -> dict[str, dict[int, bytes]] | None:
    """kind -> tile -> PNG bytes of a run folder's material textures for the tiles of ``textures``
    (tile -> albedo image [H, W, 3]); None when any is missing (a folder written before morph baked
    them) or has another size than the albedo it goes with: they are baked then."""
    import io

    from PIL import Image

    from ..export import texture_filename, to_uint8_rgb
    from .writer import MATERIAL_KINDS

    found: dict[str, dict[int, bytes]] = {kind: {} for kind in MATERIAL_KINDS}
    for tile, albedo in textures.items():
        side = to_uint8_rgb(albedo).shape[0]
        for kind in MATERIAL_KINDS:
            path = Path(folder) / "textures" / texture_filename(tile, kind)
            if not path.is_file():
                return None
            data = path.read_bytes()
            with Image.open(io.BytesIO(data)) as image:
                if image.size != (side, side):
                    return None
            found[kind][tile] = data
    return found


def run_renderer(record: RunRecord, name: str | None):
    """The renderer plugin ``name``, else the run's, else ``torch``, with the run's settings when they apply."""
    from ..config import create_plugin, default_plugin

    section = record.config.get("renderer") if record.config is not None else None
    name = name or (section.get("name") if section is not None else None) or "torch"
    if section is not None and section.get("name") == name:
        return create_plugin(record.config, "renderer")
    return default_plugin("renderer", name)


#: largest side of one turntable view (the sheet is 4·size × 2·size; 2048 -> 8192 × 4096 pixels)
MAX_TURNTABLE_SIZE = MAX_IMAGE_SIDE


def check_turntable_size(size: int, what: str = "--size") -> int:
    """``size`` if it is a usable side of one turntable view, else a ``ConfigError`` naming the range."""
    if not 8 <= int(size) <= MAX_TURNTABLE_SIZE:
        raise ConfigError(f"{what} {size} is out of range: use 8 to {MAX_TURNTABLE_SIZE} pixels per view (the "
                          f"sheet is 4 views wide and 2 high)")
    return int(size)


def _turntable(record: RunRecord, prior, coefficients: torch.Tensor, textures: dict, renderer: str | None = None,
               size: int | None = None):
    """The turntable sheet (PIL image) of ``coefficients`` [K] with ``textures``, at the run's size by default.

    It draws what the files hold (:func:`~morph.run.wear.export_view`), whose tiles ``textures`` are: a run that drew
    a body tile its layers wholly hide (``geometry.delete_hidden=false``) exports none for it under
    ``export.hidden_body=delete``."""
    from ..render.turntable import turntable_sheet
    from ..render.pipeline import TextureAlbedo

    if size is None:
        size = int(recorded_value(record.config, "run.turntable_resolution", 256))
    check_turntable_size(size, "turntable size")
    prior = export_view(prior, record.config)
    with torch.no_grad():
        verts_world = prior.vertices(coefficients[None].to(prior.bounds[0].device))[0]
    albedo = TextureAlbedo.from_topology(prior.topology, textures) if textures else None
    return turntable_sheet(verts_world, prior.topology, run_renderer(record, renderer), albedo, size)


def render_run(run: str | Path | RunRecord, output: str | Path | None = None, renderer: str | None = None,
               size: int | None = None, overwrite: bool = False) -> Path:
    """Render a run's turntable sheet (4·size × 2·size PNG) to ``output`` (default ``RUN/turntable.png``).

    ``size``: side of each view (8 to ``MAX_TURNTABLE_SIZE``); default the run's
    ``run.turntable_resolution``, else 256. An existing ``output`` is an ``OutputExistsError``
    unless ``overwrite`` (checked, with the path, before anything loads); the default output is
    the run's own ``turntable.png``, re-rendered under the run folder's claim, and its
    ``run.json`` is updated so the folder stays complete.
    """
    from ..export import write_png
    from ..owned_folder import check_output_file, claim_file, claim_folder

    if size is not None:
        check_turntable_size(size)
    given = output is not None
    if given:
        check_output_file(output, overwrite, noun="PNG")
    record = _load(run)
    output = Path(output) if output is not None else record.folder / "turntable.png"
    inside = output.resolve().parent == record.folder.resolve()
    # a file of the run folder is written under the folder's claim (run.json is updated too);
    # any other file under its own (claim_file): of two commands writing it, one writes
    claim = claim_folder(record.folder, "morph render") if inside else claim_file(output, "morph render", overwrite,
                                                                                  noun="PNG")
    with claim:
        if given and not overwrite:
            check_output_file(output, overwrite, noun="PNG")
        prior = rebuild_prior(record)
        sheet = _turntable(record, prior, record.coefficients, record.textures, renderer, size)
        write_png(output, sheet)
        if inside:
            record_file(record.folder, output.name)
    return output
