"""``morph weights list|fetch``: the model weights morph downloads by default, present or missing, and fetching them.

The sources come from the plugins (hook ``morph_weight_sources``, :mod:`morph.weight_sources`);
this module only selects, prints and calls them. ``list`` never touches the network.
"""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape

from ..console import console, err_console
from ..options import CONFIG_FILE

weights_app = typer.Typer(help="Model weights: which defaults are present, and download them.", no_args_is_help=True)

_PLUGINS_ARG = typer.Argument(None, help="Plugins (e.g. mvdream sd15 mvclip) and config overrides KEY=VALUE "
                                         "(e.g. diffusion.text_encoder=/models/sd21); default: all for list, the "
                                         "default recipe's for fetch.")


def _select(words: list[str] | None, config_file: Path | None, recipe_default: bool):
    """(sources, names asked for): the plugins named in ``words`` (or all / the recipe's), with overrides applied."""
    from morph.errors import ConfigError
    from morph.weight_sources import default_sources

    words = list(words or [])
    names = [word for word in words if "=" not in word]
    overrides = [word for word in words if "=" in word]
    config = None
    if overrides or config_file is not None or (recipe_default and not names):
        from morph.run import resolve_config

        config = resolve_config(config_file, overrides)
    sources = default_sources(config)
    if config is not None and names:
        # a named plugin other than the config's: its defaults (the overrides are for the config's plugins)
        chosen = {source.plugin for source in sources}
        sources += [source for source in default_sources(None)
                    if source.plugin in names and source.plugin not in chosen]
    known = list(dict.fromkeys(source.plugin for source in default_sources(None)))
    unknown = [name for name in names if name not in known]
    if unknown:
        raise ConfigError(f"no plugin named {', '.join(map(repr, unknown))} declares default weights; "
                          f"these do: {', '.join(known)}")
    if names:
        sources = [source for source in sources if source.plugin in names]
    return sources


@weights_app.command("list")
def list_command(
    plugins: list[str] = _PLUGINS_ARG,
    config_file: Path = CONFIG_FILE,
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
) -> None:
    """Each plugin's default weights: present or missing (offline), where they come from, what to pass instead."""
    sources = _select(plugins, config_file, recipe_default=False)
    rows = [source.as_dict() for source in sources]
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
        return
    print_sources(rows)


def print_sources(rows: list[dict]) -> None:
    """A table of the sources (plugin, part, status, source, size, licence), then per source its files, what
    was found, where it is looked for and what to pass instead, each whole on its own line (copyable)."""
    from rich.table import Table
    from rich.text import Text

    table = Table(show_lines=False, pad_edge=False)
    for column in ("plugin", "part", "status", "source, first choice first", "size", "licence"):
        table.add_column(column, overflow="fold")
    for row in rows:
        status = Text(row["status"], style="green" if row["status"] == "present" else "yellow")
        table.add_row(row["plugin"], row["part"], status, "\n".join(row["sources"]), row["size"],
                      row["licence"])
    console.print(table)
    for row in rows:
        console.print(f"{row['plugin']} {row['part']} ({row['status']}): {row['detail']}", markup=False,
                      highlight=False, soft_wrap=True)
        console.print(f"    files: {', '.join(row['files'])}", markup=False, highlight=False, soft_wrap=True)
        console.print(f"    looks first: {row['looks_first']}", markup=False, highlight=False, soft_wrap=True)
        console.print(f"    instead: {row['instead']}", markup=False, highlight=False, soft_wrap=True)
        if row["note"]:
            console.print(f"    note: {row['note']}", markup=False, highlight=False, soft_wrap=True)


@weights_app.command("fetch")
def fetch_command(
    plugins: list[str] = _PLUGINS_ARG,
    config_file: Path = CONFIG_FILE,
) -> None:
    """Download what the plugins need into the Hugging Face cache (resumable, progress bars); prints sizes, folders."""
    from morph.weight_sources import human_size

    sources = _select(plugins, config_file, recipe_default=True)
    for source in sources:
        if source.fetch is None:
            state = source.status()
            console.print(f"{source.plugin} {source.part}: nothing to download ({state.detail})", markup=False,
                          highlight=False, soft_wrap=True)
            continue
        if _online() and not source.status().present:  # offline, the fetch fails in one line instead
            err_console.print(f"downloading {escape(source.plugin)} {escape(source.part)} from "
                              f"{escape(source.sources[0])} ({escape(source.size)})", highlight=False)
        for fetched in source.fetch():
            console.print(f"{source.plugin} {source.part}: {human_size(fetched.size)} in {fetched.path} "
                          f"(from {fetched.source})", markup=False, highlight=False, soft_wrap=True)


def _online() -> bool:
    try:
        from huggingface_hub import constants
    except ImportError:
        return True
    return not constants.HF_HUB_OFFLINE


def register(app: typer.Typer) -> None:
    app.add_typer(weights_app, name="weights")
