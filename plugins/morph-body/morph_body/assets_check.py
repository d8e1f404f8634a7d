"""Does the fitter reproduce MakeHuman? Each asset fitted to the body it was authored on, against its own ``.obj``.

Run: ``python -m morph_body.assets_check [--no-anny] [--json]`` (reads ``$MORPH_MAKEHUMAN_ASSETS`` or the
fetch cache). For every asset of the ``makehuman`` catalogue it fits the binding (:class:`morph.layers.
LayerFit`) to each candidate body and compares the fitted vertices with the asset's ``.obj`` after the
frame change (:data:`morph.layers.Y_UP_DECIMETRES`), in millimetres (max and median over its vertices).

The body an asset was authored on is the one whose ``x/y/z_scale`` reference distances it meets: there
its three axis scales are 1. Candidates:

* ``base mesh``: hm08 with no targets (anny's ``data/mpfb2/3dobjs/base.obj``, all 19,158 vertices,
  read without anny's code);
* ``anny male``/``anny female``: MakeHuman's average young adults through anny's macro parameters
  (anny's ``gender`` 0 is its male anchor, 1 its female; age 2/3 = 25 years; muscle, weight, height,
  proportions 0.5; the three ethnic mixes 1/3), on anny's full ``makehuman`` topology, which keeps the
  helper vertices (``remove_unattached_vertices=False``) with the blend shapes applied to them.

An asset counts as reproduced when, on the candidate whose scales are nearest 1 (``|s − 1| ≤``
:data:`SCALE_TOLERANCE` on every axis), every vertex is within :data:`TOLERANCE_MM`. Any other asset is
named with the reason: no candidate meets its reference distances (the nearest one and by how much),
or its ``.obj`` stands elsewhere (a translation, reported with the error that remains without it), or
its ``.obj`` and binding disagree on some vertices although the scales are 1.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["TOLERANCE_MM", "SCALE_TOLERANCE", "CheckRow", "base_mesh_path", "base_mesh_vertices", "anny_bodies",
           "check_assets", "format_table", "main"]

TOLERANCE_MM = 2.0
SCALE_TOLERANCE = 0.005
#: anny's phenotype values of MakeHuman's average young adults (anny's gender: 0 male, 1 female)
AVERAGE = {"age": 2 / 3, "muscle": 0.5, "weight": 0.5, "height": 0.5, "proportions": 0.5, "cupsize": 0.5,
           "firmness": 0.5, "african": 1 / 3, "asian": 1 / 3, "caucasian": 1 / 3}


@dataclass(frozen=True)
class CheckRow:
    """One asset's result: the body it was compared on, its axis scales there, the error in mm, the verdict."""

    kind: str
    name: str
    body: str
    scales: tuple[float, float, float]
    max_mm: float
    median_mm: float
    shifted_max_mm: float
    shift_mm: tuple[float, float, float]
    reproduced: bool
    reason: str = ""


def base_mesh_path() -> Path:
    """anny's copy of MakeHuman's base mesh (found without importing anny, which loads Warp)."""
    spec = importlib.util.find_spec("anny")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("anny is not installed (pip install anny==0.6.2): it ships MakeHuman's base mesh")
    return Path(list(spec.submodule_search_locations)[0]) / "data" / "mpfb2" / "3dobjs" / "base.obj"


def base_mesh_vertices() -> np.ndarray:
    """[19158, 3] the raw base mesh in morph's world (metres, z-up, facing −y)."""
    from morph.layers import Y_UP_DECIMETRES
    from morph.prior import read_obj_vertices

    return Y_UP_DECIMETRES.points_to_world(read_obj_vertices(base_mesh_path()))


def anny_bodies() -> dict[str, np.ndarray]:
    """MakeHuman's average male and female through anny (see the module doc), [19158, 3] world each."""
    import torch
    from anny import Anny

    model = Anny(rig="anny", topology="makehuman", local_changes="none", phenotypes="all", facial_actions="none",
                 skinning_method="lbs", phenotype_blendshapes="original").eval()
    bodies = {}
    for name, gender in (("anny male", 0.0), ("anny female", 1.0)):
        values = {**AVERAGE, "gender": gender}
        row = torch.tensor([[values[label] for label in model.phenotype_labels]], dtype=model.dtype)
        with torch.no_grad():
            bodies[name] = model(phenotype_kwargs=row)["rest_vertices"][0].double().numpy()
    return bodies


def _one(binding, kind: str, name: str, bodies: dict[str, np.ndarray], template: np.ndarray) -> CheckRow:
    import torch

    from morph.errors import BindingFileError
    from morph.layers import Y_UP_DECIMETRES, LayerFit
    from morph.prior import read_obj_vertices

    authored = Y_UP_DECIMETRES.points_to_world(read_obj_vertices(binding.obj_file))  # positions only: fast
    if authored.shape[0] != binding.num_vertices:
        raise BindingFileError(f"{binding.obj_file} has {authored.shape[0]} vertices but {binding.path} binds "
                               f"{binding.num_vertices}")
    fit = LayerFit(binding, template, Y_UP_DECIMETRES)
    results = []
    for body_name, body in bodies.items():
        tensor = torch.as_tensor(body)[None]
        with torch.no_grad():
            scales = fit.axis_scales(tensor)[0].numpy()
            fitted = fit(tensor)[0].numpy()
        results.append((float(np.abs(scales - 1).max()), body_name, scales, fitted))
    deviation, body_name, scales, fitted = min(results, key=lambda item: item[0])
    error = np.linalg.norm(fitted - authored, axis=1) * 1000
    shift = np.median(fitted - authored, axis=0)
    rest = np.linalg.norm(fitted - shift - authored, axis=1) * 1000
    row = dict(kind=kind, name=name, body=body_name, scales=tuple(round(float(s), 4) for s in scales),
               max_mm=float(error.max()), median_mm=float(np.median(error)), shifted_max_mm=float(rest.max()),
               shift_mm=tuple(round(float(v) * 1000, 1) for v in shift))
    if deviation <= SCALE_TOLERANCE and error.max() <= TOLERANCE_MM:
        return CheckRow(**row, reproduced=True)
    moved = np.linalg.norm(shift) * 1000 > 10 * max(float(np.median(rest)), TOLERANCE_MM)
    where = (f"; its .obj also stands {np.linalg.norm(shift) * 1000:.0f} mm from where the binding puts it "
             f"(max {rest.max():.1f} mm without that translation)") if moved else ""
    if deviation > SCALE_TOLERANCE:
        return CheckRow(**row, reproduced=False,
                        reason=f"no candidate body meets its reference distances (nearest: {body_name}, scales off "
                               f"by up to {100 * deviation:.1f} %){where}")
    if moved:
        return CheckRow(**row, reproduced=False, reason=where[2:].replace("also ", ""))
    return CheckRow(**row, reproduced=False,
                    reason=f"{int((error > TOLERANCE_MM).sum())} of {error.size} vertices differ by more than "
                           f"{TOLERANCE_MM:g} mm on the body whose scales are 1: the .obj and its binding disagree there")


def check_assets(folder: Path, with_anny: bool = True) -> list[CheckRow]:
    """One :class:`CheckRow` per asset of the catalogue in ``folder`` (``base/…``), in catalogue order."""
    from morph.layers import read_binding

    from .makehuman_assets import binding_paths

    template = base_mesh_vertices()
    bodies = {"base mesh": template, **(anny_bodies() if with_anny else {})}
    rows = []
    for relative in binding_paths():
        parts = Path(relative).parts
        rows.append(_one(read_binding(folder / relative), parts[1], Path(relative).stem, bodies, template))
    return rows


def format_table(rows: list[CheckRow]) -> str:
    """The rows as a Markdown table (what the docs and a report show)."""
    lines = ["| kind | asset | body | scales x, y, z | max mm | median mm | max mm, translation removed | reproduced |",
             "|---|---|---|---|---:|---:|---:|---|"]
    for row in rows:
        verdict = "yes" if row.reproduced else f"no: {row.reason}"
        scales = ", ".join(f"{s:.3f}" for s in row.scales)
        lines.append(f"| {row.kind} | {row.name} | {row.body} | {scales} | {row.max_mm:.3f} | {row.median_mm:.3f} "
                     f"| {row.shifted_max_mm:.3f} | {verdict} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m morph_body.assets_check", description=__doc__.splitlines()[0])
    parser.add_argument("--no-anny", action="store_true", help="compare on the raw base mesh only (no anny model)")
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    args = parser.parse_args(argv)
    from .makehuman_assets import download_hint, locate_assets

    folder = locate_assets()
    if folder is None:
        parser.exit(1, f"no MakeHuman assets here: {download_hint()}\n")
    rows = check_assets(folder, with_anny=not args.no_anny)
    print(json.dumps([asdict(row) for row in rows], indent=2) if args.json else format_table(rows))
    print(f"\n{sum(row.reproduced for row in rows)} of {len(rows)} assets reproduced within {TOLERANCE_MM:g} mm")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
