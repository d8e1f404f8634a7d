"""Reading the layer keys of a ``geometry`` section (:class:`morph.config.wear.WearConfig`) from a resolved config or
from a run's recorded ``config.yaml`` alike (a recorded one may predate the keys: then the bare body)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from ..config.wear import DEFAULT_CLEARANCE_M, WearConfig
from ..errors import ConfigError

#: the largest geometry.clearance accepted: more lifts a garment visibly off the body
MAX_CLEARANCE_M = 0.02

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
                      delete_hidden=bool(values.get("delete_hidden", True)),
                      clearance=_clearance(values.get("clearance", DEFAULT_CLEARANCE_M)),
                      tuck_skin=_flag("tuck_skin", values.get("tuck_skin", True)))


def _flag(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false"):
        return value.strip().lower() == "true"
    raise ConfigError(f"geometry.{name}={value!r}: give true or false (e.g. geometry.{name}=false)")


def _clearance(value: Any) -> float:
    try:
        clearance = float(value)
    except (TypeError, ValueError):
        clearance = math.nan
    if not math.isfinite(clearance) or not 0.0 <= clearance <= MAX_CLEARANCE_M:
        raise ConfigError(f"geometry.clearance={value!r}: give a distance in metres from 0 (layers as their binding "
                          f"files put them) to {MAX_CLEARANCE_M} (the default, {DEFAULT_CLEARANCE_M}, is measured: "
                          f"docs/guides/assets.md)")
    return clearance
