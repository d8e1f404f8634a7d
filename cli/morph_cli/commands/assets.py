"""``morph assets list|fetch``: the layer assets plugins offer (garments, hair, proxies) and downloading them.

The catalogues come from the plugins (hook ``morph_asset_catalogues``, :mod:`morph.layers.catalogue`);
this module only selects, prints and calls them. ``list`` never touches the network.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from ..console import console

assets_app = typer.Typer(help="Layer assets (clothes, hair, brows, lashes, teeth, proxies): list and download them.",
                         no_args_is_help=True)


def _count(value) -> str:
    return "—" if value is None else str(value)


@assets_app.command("list")
def list_command(
    names: list[str] = typer.Argument(None, help="Catalogues to list (e.g. makehuman); default: all."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Each asset: kind, name, vertices, faces, tags, licence, vertices bound to helper geometry, body vertices hidden."""
    from rich import box
    from rich.table import Table

    from morph.layers import asset_catalogues, find_catalogue

    catalogues = [find_catalogue(name) for name in names] if names else asset_catalogues()
    listed = [(catalogue, catalogue.assets()) for catalogue in catalogues]
    if as_json:
        typer.echo(json.dumps([{"catalogue": catalogue.name, "plugin": catalogue.plugin, "source": catalogue.source,
                                "status": catalogue.status(), "assets": [asset.as_dict() for asset in assets]}
                               for catalogue, assets in listed], indent=2))
        return
    if not listed:
        console.print("no asset catalogues installed (morph-body offers MakeHuman's)", highlight=False)
        return
    for catalogue, assets in listed:
        table = Table(title=f"{catalogue.name}: {catalogue.description}", pad_edge=False, box=box.SIMPLE_HEAD,
                      padding=(0, 0), title_justify="left")
        for column in ("kind", "name", "verts", "faces", "helpers", "hides", "licence", "tags"):
            table.add_column(column, no_wrap=column != "tags",  # names and counts whole (80 columns); tags wrap
                             justify="right" if column in ("verts", "faces", "helpers", "hides") else "left")
        for asset in assets:
            table.add_row(asset.kind, asset.name, _count(asset.vertices), _count(asset.faces),
                          _count(asset.helper_vertices), _count(asset.hidden_vertices), asset.licence,
                          ", ".join(asset.tags))
        console.print(table)
    console.print("helpers: vertices bound to the template's helper geometry (tights, skirt, hair cap, lash strips, "
                  "teeth), not to the skin; hides: template vertices the asset hides (delete_verts)",
                  markup=False, highlight=False)
    for catalogue, assets in listed:
        console.print(f"{catalogue.name} ({catalogue.plugin}, {catalogue.licence}, {catalogue.source}): "
                      f"{catalogue.status()}", markup=False, highlight=False, soft_wrap=True)


@assets_app.command("fetch")
def fetch_command(
    name: str = typer.Argument(..., help="The catalogue to download (e.g. makehuman)."),
    dest: Path = typer.Option(None, "--dest", help="Download into DIR/<catalogue folder> instead of the morph cache."),
    url: str = typer.Option(None, "--url", help="Base URL to download from instead of the catalogue's pinned one "
                                                "(a mirror with the same files; each is still checked)."),
) -> None:
    """Download a catalogue's files, each checked against its recorded SHA-256; prints the folder."""
    from morph.layers import find_catalogue

    catalogue = find_catalogue(name)
    folder = catalogue.fetch(dest, url)  # a progress bar on stderr while it downloads; errors are one line
    console.print(f"{catalogue.name}: files in {folder}", markup=False, highlight=False, soft_wrap=True)
    if dest is not None:  # the cache is found by itself; a folder elsewhere through the variable
        console.print(f"set {catalogue.env_var}={folder} so that morph reads this copy", markup=False,
                      highlight=False, soft_wrap=True)


def register(app: typer.Typer) -> None:
    app.add_typer(assets_app, name="assets")
