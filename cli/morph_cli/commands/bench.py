"""``morph bench [SUITE...]``: run benchmark suites on one device, print and write JSON."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path

import typer

from ..console import err_console


def _options(pairs: list[str] | None) -> dict:
    from morph.errors import ConfigError

    options = {}
    for pair in pairs or ():
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--option {pair!r} is not KEY=VALUE; e.g. --option recipe_on_cpu=true")
        options[key.strip()] = value.strip()
    return options


def bench_command(
    suites: list[str] = typer.Argument(None, help="Suites to run (default: every suite for the device; "
                                                   "--list shows them)."),
    device: str = typer.Option("cpu", "--device", help="cpu or cuda: where the suites run."),
    output: Path = typer.Option(None, "--json", help="Also write the results to this JSON file."),
    quick: bool = typer.Option(False, "--quick", help="Fewer repeats and smaller sizes (smoke test)."),
    options: list[str] = typer.Option(None, "--option", help="KEY=VALUE for the suites, repeatable: "
                                      "recipe_on_cpu=true, full_size_on_cpu=true, geometry=NAME, repeats=N, "
                                      "dtype=fp16|bf16|fp32, gradient_checkpointing=true, "
                                      "encoder_precision=fp32|autocast|model (the recipe's VAE encoder), "
                                      "mvdream=tiny, size=N (vae_precision's renders), body=false, wear=NAME,NAME "
                                      "and resolution=N (the dressing suite)."),
    list_suites: bool = typer.Option(False, "--list", help="List the suites (the core's and the plugins') and exit."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing --json file."),
) -> None:
    """Measure speed and memory per stage; prints JSON (ratios are measured within one run).

    Each suite runs on its own: a failing one records its error and the others still run. On
    CUDA each suite also reports its peak allocated GPU memory.
    """
    from morph.atomic import write_json
    from morph.bench import available_suites, run_suites
    from morph.owned_folder import claim_file

    if list_suites:
        for name, suite in available_suites().items():
            typer.echo(f"{name:10s} {'/'.join(suite.devices):9s} {suite.description}")
        return
    chosen = _options(options)
    chosen["quick"] = quick
    claim = claim_file(output, "morph bench", overwrite, option="--json", noun="JSON file",
                       example="bench.json") if output else contextlib.nullcontext()
    with claim:  # before the suites run, which take minutes
        results = run_suites(suites or None, device, chosen,
                             progress=lambda name: err_console.print(f"[bold]bench {name}[/] ({device}) …",
                                                                     highlight=False))
        typer.echo(json.dumps(results, indent=2))
        if output:
            write_json(output, results)


def register(app: typer.Typer) -> None:
    app.command("bench")(bench_command)
