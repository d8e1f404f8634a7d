"""``morph list-plugins`` and ``morph check-plugin``."""

from __future__ import annotations

import json

import typer
from rich.markup import escape

from ..console import console


def _show_one(name: str, kind: str | None, as_json: bool) -> None:
    """``morph list-plugins NAME``: description, where it comes from, and its default config as YAML."""
    from omegaconf import OmegaConf

    from morph.config.describe import describe_yaml
    from morph.errors import PluginError, PluginNotFoundError
    from morph.registry import closest_match, get_plugin_class, list_plugins

    matches = [info for info in list_plugins(kind) if info.name == name]
    if not matches:
        if kind:
            get_plugin_class(kind, name)  # raises, naming the installed ones and a close match
        hint = closest_match(name, {info.name for info in list_plugins()})
        raise PluginNotFoundError(f"no plugin named {name!r}" + (f" (did you mean {hint!r}?)" if hint else "")
                                  + "; `morph list-plugins` lists them")
    if len(matches) > 1:
        raise PluginError(f"{name!r} names plugins of several kinds ({', '.join(i.kind for i in matches)}); "
                          f"choose one with --kind")
    info = matches[0]
    cls = get_plugin_class(info.kind, info.name)
    defaults = OmegaConf.structured(cls.Config)
    if as_json:
        typer.echo(json.dumps({**info.as_dict(), "status": "ok", "description": cls.description,
                               "config": OmegaConf.to_container(defaults)}, indent=2))
        return
    console.print(f"[bold]{escape(f'{info.kind}:{info.name}')}[/] — {escape(str(cls.description))}", highlight=False)
    console.print(f"from {info.distribution} {info.version} ({info.target})", highlight=False, markup=False)
    typer.echo(f"# default config: section `{info.kind}:` of a run config (`{info.kind}.KEY=VALUE`)")
    typer.echo(describe_yaml(cls.Config), nl=False)


def list_plugins_command(
    name: str = typer.Argument(None, help="Show one plugin: its description and default config as YAML."),
    check: bool = typer.Option(False, "--check", help="Import every plugin and report its status."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table."),
    kind: str = typer.Option(None, "--kind", help="Only this kind: geometry, renderer, diffusion, metric."),
) -> None:
    """List installed plugins (from package metadata; --check imports them); NAME shows one in detail."""
    if name is not None:
        _show_one(name, kind, as_json)
        return
    from morph.registry import list_plugins

    infos = list_plugins(kind, check=check)
    if as_json:
        typer.echo(json.dumps([info.as_dict() for info in infos], indent=2))
        return
    console.print(plugins_table(infos))


def plugins_table(infos):
    """The listing as a rich table that wraps, never cuts: names whole, descriptions and errors wrapped.

    Short columns keep their full width (``no_wrap``, ``min_width`` of their longest entry); the
    distribution shares its cell with the version, and the description takes what is left.
    """
    from rich import box
    from rich.table import Table

    def widest(values, header: str) -> int:
        return max([len(header), *(len(v) for v in values)])

    kinds, names = [i.kind for i in infos], [i.name for i in infos]
    distributions = [str(i.distribution) for i in infos]
    table = Table(box=box.SIMPLE_HEAD, pad_edge=False)
    table.add_column("kind", no_wrap=True, min_width=widest(kinds, "kind"))
    table.add_column("name", no_wrap=True, min_width=widest(names, "name"))
    table.add_column("distribution", min_width=widest(distributions, "distribution"), overflow="fold")
    table.add_column("status", no_wrap=True)
    table.add_column("description / error", ratio=1, overflow="fold")
    for info in infos:
        style = {"ok": "green", "error": "red"}.get(info.status, "")
        table.add_row(escape(info.kind), escape(info.name), escape(f"{info.distribution} {info.version}"),
                      f"[{style}]{info.status}[/]" if style else info.status,
                      escape(str(info.error or info.description)))
    return table


def check_plugin_command(
    plugin: str = typer.Argument(..., help="KIND:NAME, e.g. geometry:body"),
    pytest_args: list[str] = typer.Argument(None, help="Extra arguments for pytest."),
    settings: list[str] = typer.Option(None, "--set", help="Plugin setting KIND.KEY=VALUE for the suite, "
                                       "e.g. diffusion.model=PATH (repeat for several)."),
) -> None:
    """Run morph's conformance suite (morph.testing) against one installed plugin."""
    from morph.testing.runner import parse_settings, run_conformance

    from ..console import err_console

    kind, _, name = plugin.partition(":")
    overrides = parse_settings(kind, name, settings or []) if settings else {}
    report = run_conformance(kind, name, pytest_args or [], overrides)
    if report.skipped_for_weights:
        err_console.print(f"{report.skipped_for_weights} of {report.tests} tests skipped for missing weights; "
                          f"point the plugin at them to run these tests: --set {kind}.KEY=VALUE, e.g. "
                          f"--set {kind}.model=PATH\nthe first skip: {report.weights_reason}",
                          highlight=False, markup=False)
    else:
        err_console.print(f"0 of {report.tests} tests skipped for missing weights", highlight=False)
    raise typer.Exit(report.exit_code)


def register(app: typer.Typer) -> None:
    app.command("list-plugins")(list_plugins_command)
    app.command("check-plugin")(check_plugin_command)
