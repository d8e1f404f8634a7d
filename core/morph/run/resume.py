"""``morph run --resume -o DIR``: the run's own ``DIR/config.yaml``, with only resumable changes on top.

The saved config is the fully resolved one (every plugin name and setting), so a run made with
``--geom ictface``, a ``--config`` file or any override resumes as printed, without repeating
them. Command-line options may change only :data:`RESUMABLE_KEYS` (e.g. ``-n`` to extend a
finished run kept with ``run.keep_checkpoint=true``); any other difference is a ``ConfigError``
naming the key, before anything loads.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping

from omegaconf import DictConfig, OmegaConf

from ..errors import CheckpointError, ConfigError
from .config import RESUMABLE_KEYS

__all__ = ["resume_config", "changed_keys"]

_UNSET = "<unset>"


def _flat(config: DictConfig) -> dict:
    flat: dict = {}

    def walk(node, prefix: str) -> None:
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            else:
                flat[f"{prefix}{key}"] = value
    walk(OmegaConf.to_container(config, resolve=True), "")
    return flat


def changed_keys(before: DictConfig, after: DictConfig) -> list[tuple[str, object, object]]:
    """(key, before, after) for every non-resumable key whose value differs, sorted by key."""
    old, new = _flat(before), _flat(after)
    return [(key, old.get(key, _UNSET), new.get(key, _UNSET)) for key in sorted(old.keys() | new.keys())
            if key not in RESUMABLE_KEYS and old.get(key, _UNSET) != new.get(key, _UNSET)]


def resume_config(folder: str | Path, config_file: str | Path | None = None, overrides: Iterable[str] = (),
                  plugins: Mapping[str, str | None] | None = None) -> DictConfig:
    """The config to resume ``folder`` with: its ``config.yaml`` (or ``config_file``) plus ``overrides``.

    Raises ``CheckpointError`` when ``folder`` is not a run folder to resume, ``ConfigError`` when
    the command line changes a key outside ``RESUMABLE_KEYS``.
    """
    from ..config import resolve_config

    folder = Path(folder)
    saved = folder / "config.yaml"
    if not folder.is_dir():
        raise CheckpointError(f"nothing to resume: {folder} does not exist; check -o, or drop --resume to start "
                              f"a new run")
    if not saved.is_file():
        raise CheckpointError(f"nothing to resume in {folder}: it has no config.yaml (the run never started); "
                              f"drop --resume, and pass --overwrite to start it again")
    base = resolve_config(saved)
    resolved = resolve_config(config_file or saved, overrides, plugins)
    changed = changed_keys(base, resolved)
    if changed:
        shown = "; ".join(f"{key}: {old!r} -> {new!r}" for key, old, new in changed[:5])
        more = f" (and {len(changed) - 5} more)" if len(changed) > 5 else ""
        raise ConfigError(f"--resume continues {folder} with its own settings ({saved}); the command line changes "
                          f"{shown}{more}. Only {', '.join(RESUMABLE_KEYS)} may change on resume: drop the others, "
                          f"or start a new run with another -o")
    return resolved
