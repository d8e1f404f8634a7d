"""The Typer application and its error handling.

Expected failures (``MorphError``) print one message and exit 1; ``--debug`` shows the traceback.
Command modules are imported at start-up but import torch and plugins only inside commands,
so ``morph --help`` stays fast.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer
from rich.markup import escape

from morph.errors import MorphError

from .console import err_console, show_warnings_as_lines
from .faults import os_error_line
from .text_options import CheckedTextGroup

app = typer.Typer(
    name="morph",
    cls=CheckedTextGroup,  # every text value is checked as prompts are (text_options.py)
    help="Text prompt -> production-ready 3D mesh: score distillation on a 3D morphable model.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

#: modules of this package that each define ``register(app)``; commands that need one plugin
#: (``morph dev``, ``morph metric``) come from that plugin through ``morph_register_commands``
COMMAND_MODULES = ("run", "plugins", "prior", "outputs", "export", "animate", "score", "evaluate", "bench", "batch",
                   "doctor", "weights", "view", "assets")


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks of expected errors.")) -> None:
    if debug:
        os.environ["MORPH_DEBUG"] = "1"


def _register_all() -> None:
    for module_name in COMMAND_MODULES:
        full_name = f"morph_cli.commands.{module_name}"
        try:
            module = importlib.import_module(full_name)
        except ModuleNotFoundError as exc:
            if exc.name != full_name:
                raise
            continue  # command group not part of this build
        module.register(app)
    if os.environ.get("MORPH_SKIP_HOOK_COMMANDS") != "1":
        _register_hook_commands()


def _register_hook_commands() -> None:
    """Commands contributed by third-party plugins through the ``morph_register_commands`` hook."""
    from morph.hooks import get_plugin_manager, hook_load_errors

    for error in hook_load_errors():
        err_console.print(f"[yellow]warning:[/] {escape(error)}", highlight=False)
    try:
        get_plugin_manager().hook.morph_register_commands(app=app)
    except Exception as exc:  # a broken hook plugin must not take the CLI down
        err_console.print(f"[yellow]warning:[/] a morph.hooks plugin failed to add commands: {escape(str(exc))}")


_register_all()


def main() -> None:
    show_warnings_as_lines()
    from morph.interrupts import handling, quiet_until_exit

    try:
        with handling():  # Ctrl-C: the long commands stop at a safe point, a second Ctrl-C at once
            _main()
    finally:
        quiet_until_exit()  # ... and one pressed while the interpreter shuts down ends it without a traceback


def _main() -> None:
    from morph.interrupts import EXIT_CODE, interrupt_behind

    try:
        app()
    except MorphError as exc:
        if os.environ.get("MORPH_DEBUG") == "1":
            raise
        # paths print literally, and are never broken across lines (soft wrap: copyable)
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        sys.exit(1)
    except OSError as exc:  # disk full, permissions, a missing path: the machine's faults, not morph's
        if os.environ.get("MORPH_DEBUG") == "1":
            raise
        err_console.print(f"[bold red]error:[/] {escape(os_error_line(exc))}", highlight=False, soft_wrap=True)
        sys.exit(1)
    except (KeyboardInterrupt, SystemExit) as exc:
        interrupt = interrupt_behind(exc) if isinstance(exc, KeyboardInterrupt) or exc.code == EXIT_CODE else None
        if interrupt is None:
            raise
        # morph.interrupts.Interrupted carries the line saying what was kept and how to go on
        err_console.print(escape(str(interrupt) or "interrupted"), highlight=False, soft_wrap=True)
        sys.exit(EXIT_CODE)
