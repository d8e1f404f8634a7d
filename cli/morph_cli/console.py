"""Shared rich consoles: results to stdout, messages and progress to stderr."""

from rich.console import Console

console = Console()
err_console = Console(stderr=True)


def print_notice(plugin) -> None:
    """A plugin's ``notice`` (e.g. a CLIP with random weights: its scores mean nothing) on stderr, literally."""
    if getattr(plugin, "notice", ""):
        err_console.print(f"note: {plugin.notice}", highlight=False, markup=False, soft_wrap=True)
