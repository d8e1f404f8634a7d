"""``morph vrm RUN -o avatar.vrm``: a finished run's asset as a VRM 1.0 avatar (one file).

The run folder is read as ``morph edit`` reads it (complete, hashes as recorded); its prior is
rebuilt from ``config.yaml`` and must be a humanoid one: rigged, with ``humanoid_bones`` (the
VRM 1.0 / Unity bone name -> joint map of the ``HumanoidPrior`` protocol). The file is the run's
``mesh.glb`` (same shape, skeleton, textures, expressions and shape keys, in the run's
``export.rest_pose``: T rests in the T pose VRM 1.0 requires) with ``VRMC_vrm`` (:mod:`morph.export.vrm`). Its meta names the run (the prompt, else the folder) and the licences
of the prior's data, read from the prior file's metadata (``license``, ``copyright``,
``source_url``); for the in-tree body prior, whose file records ``source: MakeHuman via anny``,
that is MakeHuman's CC0.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import ExportError

__all__ = ["export_run_vrm", "data_licenses"]

#: Licences of known data sources, by a word of the prior file's ``source`` (for prior files
#: that record where their shapes came from but not under which licence).
_KNOWN_SOURCES = {
    "MakeHuman": "MakeHuman assets (base mesh, targets, rigs, skin weights): CC0 1.0 "
                 "(https://creativecommons.org/publicdomain/zero/1.0/), sampled through the anny package "
                 "(code Apache-2.0)",
    "ICT-FaceKit": "ICT FaceKit, ICT Face Model Light: MIT licence, Copyright (c) 2020 USC Institute for "
                   "Creative Technologies (https://github.com/ICT-VGL/ICT-FaceKit)",
}


def data_licenses(prior: Any, prior_name: str) -> str:
    """One paragraph: the licences of the data ``prior`` was built from, as its file records them."""
    # a dressed prior (morph.layers.DressedPrior) keeps the body's data as .inner
    model = getattr(prior, "model", None) or getattr(getattr(prior, "inner", None), "model", None)
    metadata = getattr(model, "metadata", None) or {}
    source = str(metadata.get("source", ""))
    if metadata.get("license"):
        parts = [f"{source or prior_name}: {metadata['license']} licence"]
        parts += [str(metadata[key]) for key in ("copyright", "source_url") if metadata.get(key)]
        return f"Shape data of prior {prior_name!r}: " + "; ".join(parts)
    for word, text in _KNOWN_SOURCES.items():
        if word.lower() in source.lower():
            return f"Shape data of prior {prior_name!r} ({source}): {text}"
    return (f"Shape data of prior {prior_name!r}: its licence is not recorded in the prior file"
            f"{f' (source: {source})' if source else ''}; check it before publishing this avatar")


def _run_name(record) -> str:
    config = record.config
    from ..config import recorded_value

    return str(recorded_value(config, "run.prompt", "")) or record.folder.name


def export_run_vrm(run: str | Path, output: str | Path, overwrite: bool = False, authors: list[str] | None = None) -> Path:
    """Write run ``run``'s asset as the VRM 1.0 file ``output`` (see the module doc).

    An existing ``output`` is an ``OutputExistsError`` unless ``overwrite``; a second command
    writing the same file meanwhile is a ``FolderInUseError`` (``morph.owned_folder.claim_file``).
    """
    from ..owned_folder import claim_file

    output = Path(output)
    if output.suffix.lower() != ".vrm":
        raise ExportError(f"{output}: a VRM file ends in .vrm; give e.g. -o {output.with_suffix('.vrm')}")
    # claimed before the run and its prior load: of two commands writing one file, one writes
    with claim_file(output, "morph vrm", overwrite, noun="VRM file", example="avatar.vrm"):
        return _write_run_vrm(run, output, authors)


def _write_run_vrm(run: str | Path, output: Path, authors: list[str] | None) -> Path:
    from .. import __version__
    from ..export import encode_png
    from ..export.shape_keys import component_shape_keys
    from ..export.vrm import vrm_meta, write_vrm
    from ..animation.asset import asset_at_rest
    from .folder import load_run, rebuild_prior, rest_pose_setting, shape_key_count
    from .wear import export_view

    record = load_run(run)
    prior = export_view(rebuild_prior(record), record.config)  # export.hidden_body as the run's files
    humanoid = dict(getattr(prior, "humanoid_bones", None) or {})
    if not humanoid:
        raise ExportError(f"prior {record.prior_name!r} has no humanoid bone map (humanoid_bones), so VRM cannot be "
                         f"told which joint is the hips; a VRM needs a rigged humanoid prior such as body")
    asset = asset_at_rest(prior, record.coefficients, rest_pose_setting(record.config), record.prior_name)
    pngs = {tile: encode_png(image) for tile, image in record.textures.items()} or None
    meta = vrm_meta(_run_name(record), data_licenses(prior, record.prior_name), authors=authors,
                    version=f"morph {__version__}, prior {record.prior_name} {record.prior_version}".strip())
    return write_vrm(output, asset.vertices, asset.topology, pngs, asset.joints, humanoid, meta, name=record.prior_name,
                     shape_keys=asset.shape_keys(component_shape_keys(prior, shape_key_count(record.config))))
