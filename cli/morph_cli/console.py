"""Shared rich consoles: results to stdout, messages and progress to stderr."""

from rich.console import Console
from rich.markup import escape

console = Console()
err_console = Console(stderr=True)


def print_notice(plugin) -> None:
    """A plugin's ``notice`` (e.g. a CLIP with random weights: its scores mean nothing) on stderr, literally."""
    if getattr(plugin, "notice", ""):
        err_console.print(f"note: {plugin.notice}", highlight=False, markup=False, soft_wrap=True)


def print_warning(text: str) -> None:
    """A warning for the user on stderr as one ``warning: …`` line (never Python's ``UserWarning: … file.py:123``)."""
    err_console.print(f"[yellow]warning:[/] {escape(text)}", highlight=False, soft_wrap=True)
