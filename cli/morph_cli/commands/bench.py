"""``morph bench [SUITE...]``: run benchmark suites, print and write JSON."""

from __future__ import annotations

import importlib
import json
import platform
from pathlib import Path

import typer

from ..console import err_console


def bench_command(
    suites: list[str] = typer.Argument(None, help="Suites to run (default: all): startup, prior, render, sds, run."),
    output: Path = typer.Option(None, "--json", help="Also write the results to this JSON file."),
    quick: bool = typer.Option(False, "--quick", help="Fewer repeats and smaller sizes (smoke test)."),
) -> None:
    """Measure speed and memory; prints JSON (ratios are measured within one run)."""
    from morph.atomic import write_json
    from morph.bench import SUITES
    from morph.errors import ConfigError

    chosen = suites or list(SUITES)
    unknown = [s for s in chosen if s not in SUITES]
    if unknown:
        raise ConfigError(f"unknown benchmark suite(s) {unknown}; available: {', '.join(SUITES)}")
    results = {"machine": {"platform": platform.platform(), "processor": platform.processor(),
                           "python": platform.python_version()}}
    for name in chosen:
        err_console.print(f"[bold]bench {name}[/] …", highlight=False)
        results[name] = importlib.import_module(SUITES[name]).run(quick=quick)
    text = json.dumps(results, indent=2)
    typer.echo(text)
    if output:
        write_json(output, results)


def register(app: typer.Typer) -> None:
    app.command("bench")(bench_command)
