"""Config files: reading one (``extends:`` chains), writing a resolved config, reading a run's recorded one.

Text values stay literal both ways (:mod:`morph.config.text`): a file is read with YAML 1.1's
plain resolvers, and what :func:`to_yaml` writes reads back as the same text.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from ..errors import ConfigError, ControlCharacterError
from ..input_paths import path_problem
from .text import load_yaml_text

__all__ = ["load_config_file", "to_yaml", "recorded_value"]

_MAX_EXTENDS_DEPTH = 16


def load_config_file(path: str | Path, _depth: int = 0) -> DictConfig:
    """Read a YAML file; ``extends: other.yaml`` (relative to the file) is merged underneath."""
    path = Path(path)
    problem = path_problem(path)
    if problem:
        raise ConfigError(f"config file {path} {problem}; pass a YAML file with --config")
    if _depth > _MAX_EXTENDS_DEPTH:
        raise ConfigError(f"config file {path}: `extends:` chain deeper than {_MAX_EXTENDS_DEPTH} (a cycle?)")
    try:
        data = load_yaml_text(path.read_text(encoding="utf-8"), f"config file {path}")
    except ControlCharacterError:
        raise
    except Exception as exc:
        raise ConfigError(f"config file {path} is not valid YAML: {exc}") from exc
    if not isinstance(data, DictConfig):
        raise ConfigError(f"config file {path} must hold a mapping, not {type(data).__name__}")
    if any(not re.fullmatch(r"[A-Za-z_][\w.-]{0,80}", str(key))
           or (key != "extends" and not isinstance(data._get_node(key), DictConfig)) for key in data.keys()):
        # e.g. `extends: /etc/passwd`: YAML reads such a file as one long key; never echo its contents
        raise ConfigError(f"config file {path} is not a morph config: its top level must be sections such as "
                          f"`optim:` or `run:` (see `morph run --print-config`)")
    parent = data.pop("extends", None)
    if parent is None:
        return data
    parents = [parent] if isinstance(parent, str) else list(parent)
    base = OmegaConf.create()
    for item in parents:
        base = OmegaConf.merge(base, load_config_file(path.parent / str(item), _depth + 1))
    return OmegaConf.merge(base, data)


def to_yaml(config: DictConfig) -> str:
    """The resolved config as YAML, every text value literal (read it back with ``load_config_file``)."""
    return OmegaConf.to_yaml(config, resolve=True)


def recorded_value(config: Any, key: str, default: Any = None) -> Any:
    """``section.key`` of a run's recorded config (its ``config.yaml`` read back), or ``default`` when absent or null.

    A recorded config is read as written, not merged with the schema as
    :func:`morph.run.section_config` does: runs of older versions lack newer keys, and reading a
    run folder needs none of the plugins that made it. ``config`` may be None (a run folder
    without ``config.yaml``).
    """
    node = config
    for part in key.split("."):
        if node is None or not hasattr(node, "get"):
            return default
        node = node.get(part)
    return default if node is None else node
