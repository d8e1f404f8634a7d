"""The layer keys every ``geometry`` section has beside its plugin's own: ``geometry.wear``, ``geometry.delete_hidden``.

They belong to no geometry plugin: a run wraps whichever prior it builds in a dressed prior when
``wear`` names layers (:mod:`morph.layers.outfit`, :func:`morph.run.wear.dress_for_run`), so
:func:`morph.run.resolve_config` adds these fields to the selected plugin's section and
``--print-config --describe`` describes them from here; :func:`morph.layers.wear_settings` reads them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["WearConfig", "DEFAULT_CLEARANCE_M"]

#: how far clothes, shoes, hats and hair are kept off the visible skin under them (morph.layers.clearance):
#: measured with `python -m morph_body.dress_check` (docs/guides/assets.md, "Checks")
DEFAULT_CLEARANCE_M = 0.003


@dataclass
class WearConfig:
    """The layer keys of the ``geometry`` section."""

    # layers to wear: asset names of the prior's catalogue (`morph assets list`), e.g. [male_casualsuit01, shoes01],
    # or [auto] (an outfit chosen from the prompt's words: docs/guides/assets.md); [] = the bare body (the thesis')
    wear: list[str] = field(default_factory=list)
    # hide the body polygons a layer covers (the binding files' delete_verts, by MPFB2's rule) from what is drawn and
    # optimised; false keeps them. What the exported body holds is export.hidden_body (docs: Assets, Hidden body parts)
    delete_hidden: bool = True
    # lift clothes, shoes, hats and hair this far off the visible skin under them (metres), so that no skin shows
    # through at a cuff or collar; 0 leaves each layer where its binding file puts it
    clearance: float = DEFAULT_CLEARANCE_M
    # also push the visible skin under those layers geometry.clearance below the cloth where a body outgrows it
    # (hidden by the cloth, so the dent does not show: game pipelines' "hide inner mesh"); false keeps the body's skin
    tuck_skin: bool = True
