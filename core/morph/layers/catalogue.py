"""Asset catalogues: the layers a plugin offers (``morph assets list|fetch``), gathered through a hook.

A plugin whose prior has layers made for its template (the body plugin: MakeHuman's clothes, hair,
brows, lashes, teeth, tongue and proxies, bound to ``hm08``) answers the ``morph_asset_catalogues``
hook with one :class:`AssetCatalogue` each. The core only gathers, prints and calls them; it knows
no repository, as with ``morph weights`` (:mod:`morph.weight_sources`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..errors import ConfigError
from ..hints import did_you_mean

__all__ = ["Asset", "AssetCatalogue", "asset_catalogues", "find_catalogue"]


@dataclass(frozen=True)
class Asset:
    """One layer of a catalogue.

    Attributes:
        kind: what it is (``clothes``, ``hair``, ``eyebrows``, ``eyelashes``, ``teeth``, ``tongue``,
            ``proxymeshes``).
        name: its name (unique within the catalogue).
        licence: its licence.
        vertices, faces: counts of its mesh; None while the files are not on disk.
        tags: its tags as written (``Female``, ``Casual``…); empty while not on disk.
        helper_vertices: how many of its vertices are bound to the template's helper geometry (not
            the skin); None while not on disk.
        hidden_vertices: how many template vertices it hides (``delete_verts``); None while not on disk.
        binding: the binding file (None while not on disk).
    """

    kind: str
    name: str
    licence: str
    vertices: int | None = None
    faces: int | None = None
    tags: tuple[str, ...] = ()
    helper_vertices: int | None = None
    hidden_vertices: int | None = None
    binding: Path | None = None

    def as_dict(self) -> dict:
        return {"kind": self.kind, "name": self.name, "vertices": self.vertices, "faces": self.faces,
                "tags": list(self.tags), "licence": self.licence, "helper_vertices": self.helper_vertices,
                "hidden_vertices": self.hidden_vertices, "binding": str(self.binding) if self.binding else None}


@dataclass(frozen=True)
class AssetCatalogue:
    """One plugin's set of assets.

    Attributes:
        name: what ``morph assets fetch NAME`` names (``makehuman``).
        plugin: the geometry plugin whose template the assets bind to (``body``).
        description: one line.
        source: where the files come from (repository and commit).
        licence: the files' licence.
        env_var: the variable that points at an unpacked copy.
        locate: offline: the folder holding the files (variable, then fetch cache), or None.
        status: offline: one line, where the files were found or how to get them.
        assets: the assets; counts filled in from the files when :attr:`locate` finds them.
        fetch: ``fetch(dest, url)`` downloads the files (into ``dest`` or the morph cache), returns the folder.
        frame: the binding files' frame (a :class:`morph.layers.BindingFrame`); None: MakeHuman's y-up
            decimetres (:data:`morph.layers.Y_UP_DECIMETRES`).
        template: the template the bindings number their vertices on (``hm08``); a prior must say it
            has that template (its file's metadata ``template``) before it wears them. "": no check.
    """

    name: str
    plugin: str
    description: str
    source: str
    licence: str
    env_var: str
    locate: Callable[[], Path | None]
    status: Callable[[], str]
    assets: Callable[[], list[Asset]]
    fetch: Callable[[Path | None, str | None], Path]
    frame: Any = None
    template: str = ""


def asset_catalogues() -> list[AssetCatalogue]:
    """Every installed plugin's catalogues (hook ``morph_asset_catalogues``), in plugin order."""
    from ..hooks import get_plugin_manager

    found: list[AssetCatalogue] = []
    for answer in get_plugin_manager().hook.morph_asset_catalogues():
        found.extend(answer or [])
    return found


def find_catalogue(name: str) -> AssetCatalogue:
    """The catalogue called ``name``; ``ConfigError`` naming the installed ones (and a close match)."""
    catalogues = asset_catalogues()
    for catalogue in catalogues:
        if catalogue.name == name:
            return catalogue
    names = [catalogue.name for catalogue in catalogues]
    hint = did_you_mean(name, names)
    installed = ", ".join(names) if names else "none (install morph-body for MakeHuman's assets)"
    raise ConfigError(f"no asset catalogue named {name!r}{hint}; installed: {installed}")
