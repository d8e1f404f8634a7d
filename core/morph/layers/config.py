"""Reading the layer keys of a ``geometry`` section (:class:`morph.config.wear.WearConfig`) from a resolved config or
from a run's recorded ``config.yaml`` alike (a recorded one may predate the keys: then the bare body)."""

from __future__ import annotations

import dataclasses
from typing import Any

from ..config.wear import WearConfig

__all__ = ["WearConfig", "wear_settings"]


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
