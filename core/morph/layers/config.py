"""The layer keys every ``geometry`` section has beside its plugin's own: ``geometry.wear``, ``geometry.delete_hidden``.

They belong to no geometry plugin: the run wraps whichever prior it builds in a
:class:`~morph.layers.outfit.DressedPrior` when ``wear`` names layers
(:func:`morph.run.wear.dress_for_run`), so :func:`morph.run.resolve_config` adds these fields to
the selected plugin's section, and :func:`wear_settings` reads them back from a resolved config or
from a run's recorded ``config.yaml`` alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

__all__ = ["WearConfig", "wear_settings"]


@dataclass
class WearConfig:
    """The layer keys of the ``geometry`` section."""

    # layers to wear: asset names of the prior's catalogue (`morph assets list`), e.g. [male_casualsuit01, shoes01],
    # or [auto] (an outfit chosen from the prompt's words: docs/guides/assets.md); [] = the bare body (the thesis')
    wear: list[str] = field(default_factory=list)
    # hide the body polygons a layer covers (the binding files' delete_verts, by MPFB2's rule); false keeps them
    delete_hidden: bool = True


def wear_settings(config: Any) -> WearConfig:
    """The :class:`WearConfig` of ``config``'s ``geometry`` section (a resolved config or a recorded one, which may
    lack the keys: then the defaults, the bare body). A text value is read as comma-separated names."""
    section = config.get("geometry") if config is not None and hasattr(config, "get") else None
    values = {}
    for item in dataclasses.fields(WearConfig):
        value = section.get(item.name) if section is not None and hasattr(section, "get") else None
        if value is not None:
            values[item.name] = value
    wear = values.get("wear", [])
    if isinstance(wear, str):
        wear = [part for part in wear.split(",")]
    return WearConfig(wear=[str(name).strip() for name in wear if str(name).strip()],
                      delete_hidden=bool(values.get("delete_hidden", True)))
