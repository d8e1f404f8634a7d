"""Shared rich consoles: results to stdout, messages and progress to stderr."""

from rich.console import Console
from rich.markup import escape

# soft_wrap: a line is never broken by rich at the console's width (80 when not a terminal), so a path
# or a message reaches a pipe, a log or a test whole; a terminal wraps long lines itself
console = Console(soft_wrap=True)
err_console = Console(stderr=True, soft_wrap=True)


def print_notice(plugin) -> None:
    """A plugin's ``notice`` (e.g. a CLIP with random weights: its scores mean nothing) on stderr, literally."""
    if getattr(plugin, "notice", ""):
        err_console.print(f"note: {plugin.notice}", highlight=False, markup=False, soft_wrap=True)


def print_warning(text: str) -> None:
    """A warning for the user on stderr as one ``warning: …`` line (never Python's ``UserWarning: … file.py:123``)."""
    err_console.print(f"[yellow]warning:[/] {escape(text)}", highlight=False, soft_wrap=True)


def show_warnings_as_lines() -> None:
    """Every Python warning a command lets through printed by :func:`print_warning` (its message, one line,
    no source path), and numpy's floating-point notes ("invalid value encountered in divide") not at all:
    morph checks values itself and names the bad input, so those notes are only noise in front of it."""
    import warnings

    warnings.filterwarnings("ignore", message=r".* encountered in ", category=RuntimeWarning)

    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ARG001
        print_warning(str(message))

    # not while warnings are being recorded (``catch_warnings(record=True)``: a caller or a test collects them)
    if getattr(warnings._showwarnmsg_impl, "__name__", "") == "_showwarnmsg_impl":
        warnings.showwarning = show
