"""The command line's shorthands for config keys: one table for every command and the prompts reader.

``morph run --geom ictface --seed 3 -p "a captain"`` is ``geometry.name=ictface run.seed=3
run.prompt=a captain``; a prompts file's ``seed`` column is ``run.seed`` of its row. Commands
(``run``, ``batch``, ``eval``, ``score``), ``--resume``'s messages and :mod:`morph.batch.prompts`
read the mapping from here. An option's value enters the config typed
(:func:`shorthand_values` -> ``resolve_config(values=...)``), never as dotlist text.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["PLUGIN_FLAGS", "SHORTHANDS", "PROMPT_COLUMNS", "shorthand_values"]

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
    "model": "metric.model",
    "prompt": "run.prompt",
    "output": "run.output",
    "seed": "run.seed",
    "iterations": "optim.iterations",
    "device": "run.device",
    "threads": "run.threads",
    "wear": "geometry.wear",
}

#: shorthands whose config key is a list: a text value is comma-separated items (``--wear shoes01,fedora01``)
LIST_SHORTHANDS = ("wear",)

#: the shorthands a prompts file's columns may use: not its own ``prompt`` column, not ``output``
#: (batch names each row's folder), not ``model`` (in a table of prompts it would read as the
#: diffusion model; write ``metric.model`` there)
PROMPT_COLUMNS = {name: key for name, key in SHORTHANDS.items() if name not in ("prompt", "output", "model")}


def shorthand_values(options: Mapping[str, Any]) -> dict[str, Any]:
    """``{"seed": 3, "prompt": "a captain", "device": None}`` -> ``{"run.seed": 3, "run.prompt": "a captain"}``.

    Options not given (``None``) are left out; the result is ``resolve_config``'s ``values``
    (typed: a prompt is the text as typed, a path its text).
    """
    return {SHORTHANDS[name]: _listed(name, value) for name, value in options.items() if value is not None}


def _listed(name: str, value: Any) -> Any:
    if name in LIST_SHORTHANDS and isinstance(value, str):
        return [part.strip() for part in value.split(",") if part.strip()]
    return value
