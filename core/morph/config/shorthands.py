"""The command line's shorthands for config keys: one table for every command and the prompts reader.

``morph run --geom ictface --seed 3`` is ``geometry.name=ictface run.seed=3``; a prompts file's
``seed`` column is ``run.seed`` of its row. Commands (``run``, ``batch``, ``eval``, ``score``),
``--resume``'s messages and :mod:`morph.batch.prompts` read the mapping from here.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["PLUGIN_FLAGS", "SHORTHANDS", "shorthand_dotlist"]

#: plugin section -> the command-line option that picks its plugin
PLUGIN_FLAGS = {"geometry": "--geom", "renderer": "--renderer", "diffusion": "--diffusion", "metric": "--metric"}

#: shorthand (a command-line option's name, or a prompts-file column) -> the config key it sets
SHORTHANDS = {
    "geometry": "geometry.name",
    "geom": "geometry.name",
    "renderer": "renderer.name",
    "diffusion": "diffusion.name",
    "diffusion_path": "diffusion.model",
    "metric": "metric.name",
    "seed": "run.seed",
    "iterations": "optim.iterations",
    "device": "run.device",
}


def shorthand_dotlist(values: Mapping[str, Any]) -> list[str]:
    """``{"seed": 3, "diffusion_path": None}`` -> ``["run.seed=3"]``: shorthands as dotlist overrides.

    ``None`` values are left out; text values must already be dotlist text
    (:func:`morph.dotlist.yaml_quote`).
    """
    return [f"{SHORTHANDS[name]}={value}" for name, value in values.items() if value is not None]
