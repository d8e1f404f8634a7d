"""Plugin instances kept alive between the rows one worker runs.

Loading a diffusion model takes seconds to minutes; a batch worker builds each plugin once and
hands the same instance to every later row whose section config is identical. The key is the
plugin section's resolved config (``geometry``, ``renderer``, ``diffusion``, ``metric``), so a
row that overrides e.g. ``diffusion.model`` gets its own instance.

One instance per section is kept: a row that needs a different one replaces it (two diffusion
models rarely fit on one GPU together). Plugins must therefore keep no per-run state between
calls — the protocols are stateless by contract (see :mod:`morph.protocols`).
"""

from __future__ import annotations

import json
from typing import Any

from omegaconf import DictConfig, OmegaConf

__all__ = ["PluginCache"]


class PluginCache:
    """``cache(config, section)`` — a drop-in for :func:`morph.config.create_plugin` that reuses.

    ``built`` counts the instances constructed so far (a worker reports it per row, so the index
    shows that weights were loaded once per worker).
    """

    def __init__(self) -> None:
        self._instances: dict[str, tuple[str, Any]] = {}
        self.built = 0

    @staticmethod
    def key(config: DictConfig, section: str) -> str:
        """The section's resolved config as canonical JSON."""
        return json.dumps(OmegaConf.to_container(config[section], resolve=True), sort_keys=True)

    def __call__(self, config: DictConfig, section: str) -> Any:
        from ..config import create_plugin

        key = self.key(config, section)
        cached = self._instances.get(section)
        if cached is not None and cached[0] == key:
            return cached[1]
        self._instances.pop(section, None)  # drop the old instance before loading the new one
        instance = create_plugin(config, section)
        self._instances[section] = (key, instance)
        self.built += 1
        return instance

    def holds(self, config: DictConfig, section: str) -> bool:
        """True when the next call for ``section`` returns the cached instance (nothing to load or locate)."""
        cached = self._instances.get(section)
        return cached is not None and cached[0] == self.key(config, section)

    def __contains__(self, section: str) -> bool:
        return section in self._instances

    def clear(self) -> None:
        self._instances.clear()
