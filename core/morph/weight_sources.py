"""The model weights morph downloads by default, as plugins declare them (``morph weights list|fetch``).

Each plugin that reads downloaded weights answers the ``morph_weight_sources`` hook with one
:class:`DefaultSource` per part it needs (MVDream: checkpoint, tokenizer, text encoder). A source
says what it is (repository, files, size, licence), where the plugin looks first and what a user
may pass instead, and carries two functions: ``status`` (offline: is it on disk or in the cache?)
and ``fetch`` (download it; the plugin chooses how, e.g. ``huggingface_hub``). The core only
gathers and prints them; it knows no repository.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

__all__ = ["DefaultSource", "SourceStatus", "Fetched", "default_sources", "human_size"]


@dataclass(frozen=True)
class SourceStatus:
    """Whether a source is usable now without a download.

    Attributes:
        present: found on disk or in a cache.
        detail: where it was found, or what was looked for and not found.
    """

    present: bool
    detail: str


@dataclass(frozen=True)
class Fetched:
    """What a fetch left on disk: the folder or file, and the bytes of the files it holds."""

    path: Path
    size: int
    source: str


@dataclass(frozen=True)
class DefaultSource:
    """One default download of one plugin.

    Attributes:
        plugin: the plugin that reads it, e.g. "mvdream" (what ``morph weights fetch PLUGIN`` names).
        part: which part, e.g. "checkpoint", "tokenizer".
        model: what it is, e.g. "MVDream sd-v2.1-base-4view".
        sources: repositories or URLs in the order they are tried (the first is the default).
        files: the files needed from the source.
        size: approximate download size, e.g. "5.2 GB".
        licence: the model's licence.
        looks_first: where the plugin looks before any download.
        instead: what a user may pass instead (a flag or setting with a local path).
        status: offline check (never downloads).
        fetch: downloads it; None when nothing needs downloading (e.g. part of another file).
        note: one more line for the table (e.g. why a source is listed).
    """

    plugin: str
    part: str
    model: str
    sources: tuple[str, ...]
    files: tuple[str, ...]
    size: str
    licence: str
    looks_first: str
    instead: str
    status: Callable[[], SourceStatus]
    fetch: Callable[[], list[Fetched]] | None = None
    note: str = ""

    def as_dict(self) -> dict:
        state = self.status()
        return {"plugin": self.plugin, "part": self.part, "model": self.model, "sources": list(self.sources),
                "files": list(self.files), "size": self.size, "licence": self.licence,
                "looks_first": self.looks_first, "instead": self.instead, "note": self.note,
                "status": "present" if state.present else "missing", "detail": state.detail}


def default_sources(config=None) -> list[DefaultSource]:
    """Every installed plugin's default sources (hook ``morph_weight_sources``), plugin by plugin.

    ``config``: a resolved run config (its ``diffusion``/``metric`` settings replace the defaults),
    else None.
    """
    from .hooks import get_plugin_manager

    found: list[DefaultSource] = []
    for answer in get_plugin_manager().hook.morph_weight_sources(config=config):
        found.extend(answer or [])
    return found


def human_size(size: int) -> str:
    """Bytes as a user reads them: 1.6 MB, 5.2 GB."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.1f} {unit}"
    return f"{size} B"
