"""The names the face's expression targets are exported under: ARKit's (default) or ICT's own.

Face-capture apps (Live Link Face, ARKit, VTuber tools) send ARKit's 52 names, so by default
the prior renames ICT FaceKit's shapes through :data:`morph.rigs.arkit.ICT_FACEKIT`:

* one-to-one shapes take the ARKit name (``eyeBlink_L`` -> ``eyeBlinkLeft``; ICT's ``_L`` is the
  subject's left, +x in morph's frame, as ARKit's ``Left`` is — measured, see that module);
* ARKit's ``browInnerUp`` and ``cheekPuff``, which ICT splits into halves, are the sum of the two;
* ``tongueOut`` is missing (ICT has no such shape): it is named in ``morph prior info``;
* every other ICT shape (``cheekRaiser_L/R``, ``PupilDilate_L/R``, and a split half whose partner
  is absent from a reduced model) keeps its ICT name, after the ARKit ones.

Expressions play no part in the optimisation (they are frozen at 0 during synthesis), so the
renaming is done once, on the topology, when the prior loads: GLB morph targets
(``mesh.extras.targetNames``), USD blend shapes, ``morph view``'s sliders and motion readers all
see the same names. ``geometry.expression_names: ict`` keeps ICT's own names.
"""

from __future__ import annotations

import dataclasses

import torch

from morph.rigs.arkit import ARKIT_BLENDSHAPES, ICT_FACEKIT, arkit_coverage
from morph.config import StrEnum
from morph.errors import ConfigError
from morph.types import MeshTopology

__all__ = ["ExpressionNames", "NAMING_MODES", "check_naming", "arkit_named", "naming_info"]

class ExpressionNames(StrEnum):
    """``geometry.expression_names`` (member name = value: omegaconf writes an Enum field by name)."""

    arkit = "arkit"
    ict = "ict"


#: ``geometry.expression_names`` values.
NAMING_MODES = tuple(ExpressionNames)


def check_naming(mode: str) -> str:
    if mode not in NAMING_MODES:
        raise ConfigError(f"geometry.expression_names={mode!r}; choose arkit (ARKit's 52 names, what "
                          f"face-capture apps send) or ict (ICT FaceKit's own names)")
    return str(mode)


def arkit_named(topology: MeshTopology) -> MeshTopology:
    """``topology`` with its ICT-named expressions renamed and summed into ARKit's (see module doc).

    ``expression_deltas`` [E, N, 3] -> [E', N, 3]: the ARKit shapes ICT has, in ARKit order
    (:data:`ARKIT_BLENDSHAPES`), then the unmapped ICT shapes in model order. Sums are taken in
    float64 and cast back to the deltas' dtype.
    """
    names = list(topology.expression_names)
    deltas = topology.expression_deltas
    if deltas is None or not names:
        return topology
    index = {name: e for e, name in enumerate(names)}
    out_names, rows, used = [], [], set()
    for arkit in ARKIT_BLENDSHAPES:
        sources = ICT_FACEKIT[arkit]
        if not sources or not all(source in index for source in sources):
            continue
        out_names.append(arkit)
        rows.append(deltas[[index[source] for source in sources]].double().sum(dim=0).to(deltas.dtype))
        used.update(sources)
    for name in names:
        if name not in used:
            out_names.append(name)
            rows.append(deltas[index[name]])
    return dataclasses.replace(topology, expression_names=tuple(out_names),
                               expression_deltas=torch.stack(rows).contiguous())


def naming_info(mode: str, ict_names: tuple[str, ...]) -> dict:
    """The rows ``morph prior info ictface`` shows about expression names (JSON-able).

    ``ict_names``: the model's ICT shape names. The ARKit coverage holds in both modes: a
    capture in ARKit names drives an ICT-named asset through the same table.
    """
    mapped, missing = arkit_coverage(ict_names)
    consumed = {source for arkit in mapped for source in ICT_FACEKIT[arkit]}
    summed = [f"{arkit} = {' + '.join(ICT_FACEKIT[arkit])}" for arkit in mapped
              if len(ICT_FACEKIT[arkit]) > 1]
    return {
        "expression_names_mode": (f"{mode} (ARKit's names; geometry.expression_names=ict keeps ICT's)"
                                  if mode == "arkit" else
                                  f"{mode} (ICT FaceKit's names; geometry.expression_names=arkit gives ARKit's)"),
        "arkit_shapes": f"{len(mapped)} of {len(ARKIT_BLENDSHAPES)} mapped"
                        + (f" ({len(summed)} summed from ICT halves)" if summed else ""),
        "arkit_missing": missing,
        "arkit_summed": summed,
        "ict_only_expressions": [name for name in ict_names if name not in consumed],
    }
