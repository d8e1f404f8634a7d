"""``morph run --resume -o DIR``: the run's own ``DIR/config.yaml``, with only resumable changes on top.

The saved config is the fully resolved one (every plugin name and setting), so a run made with
``--geom ictface``, a ``--config`` file or any override resumes as printed, without repeating
them. Command-line options may change only :data:`RESUMABLE_KEYS` (e.g. ``-n`` to extend a
finished run kept with ``run.keep_checkpoint=true``); any other difference is a ``ConfigError``
naming the key, before anything loads.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterable, Mapping

from omegaconf import DictConfig, OmegaConf

from ..errors import CheckpointError, ConfigError
from .checkpoint import CHECKPOINT_NAME
from .config import RESUMABLE_KEYS

__all__ = ["resume_config", "resume_folder", "changed_keys"]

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


def resume_folder(config: DictConfig) -> Path:
    """The folder ``morph run --resume`` continues: ``run.output``, else ``runs/<prompt slug>``.

    Without either there is nothing to name it by (the default would be ``runs/reconstruction``,
    a folder the user never made): a ``CheckpointError`` asks for ``-o``, naming resumable runs.
    """
    from .resolve import section_config
    from .folder import output_folder

    run = section_config(config, "run")
    if str(run.output).strip() or str(run.prompt).strip() or str(run.reference).strip():
        return output_folder(config)
    runs = sorted(p.parent for p in Path("runs").glob(f"*/{CHECKPOINT_NAME}"))[:3] if Path("runs").is_dir() else []
    example = runs[0] if runs else Path("runs") / "an-old-sea-captain"
    listed = f" (resumable here: {', '.join(map(str, runs))})" if runs else ""
    raise CheckpointError(f"--resume needs the run folder to continue: pass it with -o, e.g. "
                          f"`morph run --resume -o {example}`{listed}")


def _plugin_changes(saved: DictConfig, overrides: Iterable[str], plugins: Mapping[str, str | None] | None,
                    values: Mapping[str, Any] | None = None) -> list:
    """(section, saved name, asked name, how it was asked) for every plugin the command line would swap."""
    from ..config.sections import PLUGIN_SECTIONS
    from ..config.shorthands import PLUGIN_FLAGS

    asked = {section: (name, f"{PLUGIN_FLAGS[section]} {name}") for section, name in (plugins or {}).items() if name}
    for item in overrides:
        key, _, value = item.partition("=")
        section, _, field = key.strip().partition(".")
        if field == "name" and section in PLUGIN_SECTIONS:
            asked[section] = (value.strip().strip("'\""), item)
    for key, value in (values or {}).items():
        section, _, field = key.partition(".")
        if field == "name" and section in PLUGIN_SECTIONS and value is not None:
            asked[section] = (str(value), f"{key}={value}")
    changes = []
    for section, (name, how) in asked.items():
        before = OmegaConf.select(saved, f"{section}.name", default=None)
        if before is not None and str(before) != name:
            changes.append((section, str(before), name, how))
    return changes


def _saved_config(folder: Path) -> Path:
    """``folder/config.yaml``; restored from ``checkpoint.pt`` (which holds the same) when it is empty or damaged."""
    from ..atomic import write_text
    from .checkpoint import load_checkpoint

    saved = folder / "config.yaml"
    try:
        readable = bool(saved.read_text(encoding="utf-8").strip()) and OmegaConf.load(saved) is not None
    except Exception:  # noqa: BLE001 - unreadable YAML of any kind: the checkpoint's copy is the run's config
        readable = False
    if readable:
        return saved
    if not (folder / CHECKPOINT_NAME).is_file():
        raise CheckpointError(f"nothing to resume in {folder}: its config.yaml is empty or damaged and it has no "
                              f"{CHECKPOINT_NAME} (the run stopped before its first checkpoint); start it again with "
                              f"`morph run -p PROMPT -o {folder} --overwrite`")
    write_text(saved, load_checkpoint(folder).config_yaml)
    return saved


def _check_saved_matches_checkpoint(folder: Path, saved: Path, base: DictConfig) -> None:
    """An edited ``config.yaml`` is named as such (the run continues with the config its checkpoint holds)."""
    if not (folder / CHECKPOINT_NAME).is_file():
        return
    from ..config.text import read_yaml_literal
    from .checkpoint import load_checkpoint

    started = read_yaml_literal(load_checkpoint(folder).config_yaml, str(folder / CHECKPOINT_NAME))
    edited = changed_keys(started, base)
    if edited:
        shown = "; ".join(f"{key}: {old!r} -> {new!r}" for key, old, new in edited[:3])
        raise ConfigError(f"{saved} differs from the config {folder / CHECKPOINT_NAME} was written with ({shown}); a "
                          f"resumed run keeps its settings: undo the edit (or delete {saved}: it is restored from "
                          f"the checkpoint), or start a new run with another -o")


def resume_config(folder: str | Path, config_file: str | Path | None = None, overrides: Iterable[str] = (),
                  plugins: Mapping[str, str | None] | None = None,
                  values: Mapping[str, Any] | None = None) -> DictConfig:
    """The config to resume ``folder`` with: its ``config.yaml`` (or ``config_file``) plus ``overrides``
    and the typed ``values`` (``resolve_config``'s layers).

    Raises ``CheckpointError`` when ``folder`` is not a run folder to resume, ``ConfigError`` when
    the command line changes a key outside ``RESUMABLE_KEYS`` (a plugin swap, e.g. ``--geom``,
    is named as such, before the other plugin's settings could be blamed on the run's own config).
    """
    from .resolve import resolve_config
    from ..owned_folder import marker_kind
    from .folder import RUN_FOLDER

    folder = Path(folder)
    overrides = list(overrides)
    if folder.exists() and not folder.is_dir():
        raise CheckpointError(f"nothing to resume: -o {folder} is a file, not a run folder; check -o")
    if not folder.is_dir():
        raise CheckpointError(f"nothing to resume: {folder} does not exist; check -o, or drop --resume to start "
                              f"a new run")
    if marker_kind(folder, RUN_FOLDER) is None and not (folder / CHECKPOINT_NAME).is_file():
        raise CheckpointError(f"nothing to resume: {folder} is not a run folder (morph did not make it: no "
                              f".morph-folder, config.yaml or {CHECKPOINT_NAME}); check -o")
    saved = _saved_config(folder)
    base = resolve_config(saved)
    _check_saved_matches_checkpoint(folder, saved, base)
    swaps = _plugin_changes(base, overrides, plugins, values)
    if swaps:
        shown = "; ".join(f"{how} would change {section}.name from {before!r} to {name!r}"
                          for section, before, name, how in swaps)
        dropped = " and ".join(how for *_, how in swaps)
        raise ConfigError(f"--resume continues {folder} with its own plugins ({saved}); {shown}, which a resumed run "
                          f"cannot change: drop {dropped}, or start a new run with another -o")
    resolved = resolve_config(config_file or saved, overrides, plugins, values=values)
    changed = changed_keys(base, resolved)
    if changed:
        shown = "; ".join(f"{key}: {old!r} -> {new!r}" for key, old, new in changed[:5])
        more = f" (and {len(changed) - 5} more)" if len(changed) > 5 else ""
        raise ConfigError(f"--resume continues {folder} with its own settings ({saved}); the command line changes "
                          f"{shown}{more}. Only {', '.join(RESUMABLE_KEYS)} may change on resume: drop the others, "
                          f"or start a new run with another -o")
    return resolved
