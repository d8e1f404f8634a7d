"""Every text value typed on the command line is checked as prompts are, before its command parses it.

A control character in ``--author``, ``eval --name``, a path or any other text option would
reach the terminal (``ESC [2J`` clears it) and the files morph writes (a VRM's meta, a report's
table), and an empty value (``--name ''``; ``-o ''``, which is the current folder) is never what
was meant. :class:`CheckedTextGroup`, the root group of the app, applies
:func:`morph.config.text.check_text` to the raw text of every parameter of the command it is
about to run (``str``, ``Path`` and lists of them alike), so a new option cannot skip the check.

A ``KEY=VALUE`` item of a repeatable parameter (overrides, ``--set``, ``--baseline``) is named by
its key, as the config layer names it, and its value may be empty (``sds.negative_prompt=``).
"""

from __future__ import annotations

import re
from typing import Any

from typer.core import TyperGroup

__all__ = ["CheckedTextGroup", "check_command_text", "parameter_label", "is_text_parameter"]

_KEY = re.compile(r"[A-Za-z_][\w.\-]*")


def parameter_label(param) -> str:
    """How messages name ``param``: its long flag (``--author``), or its name as a metavar (``RUN``).

    The ``KEY=VALUE`` argument of the commands that run the engine is "command-line overrides", the
    words :func:`morph.run.resolve_config` uses for it.
    """
    if param.param_type_name == "argument":
        return "command-line overrides" if param.name == "overrides" else (param.metavar or param.name).upper()
    flags = [opt for opt in param.opts + param.secondary_opts if opt.startswith("--")]
    return max(flags, key=len) if flags else param.opts[0]


def is_text_parameter(param) -> bool:
    """Whether ``param`` takes text (not a switch or a number): the parameters :func:`check_command_text` checks."""
    annotation = param.type_descriptor.annotation
    return annotation not in (bool, int, float) and param.name not in ("help", "install_completion",
                                                                         "show_completion")


def _empty_hint(param) -> str:
    if param.param_type_name == "option" and not param.required:
        default = param.default
        if default not in (None, (), []) and not callable(default):
            return f"give a value, or leave {parameter_label(param)} out for its default ({default})"
        return f"give a value, or leave {parameter_label(param)} out"
    return "give a value"


def _check_value(param, value: Any) -> None:
    from morph.config.text import check_text

    label = parameter_label(param)
    items = value if isinstance(value, (list, tuple)) else [value]
    for item in items:
        if not isinstance(item, str):
            continue  # a default that is not text (None, a Path object)
        key, sep, rest = item.partition("=")
        if isinstance(value, (list, tuple)) and sep and _KEY.fullmatch(key):
            check_text(rest, f"{label}: {key}")
            continue
        check_text(item, label, empty_hint=_empty_hint(param))


def _checked(param):
    """``param`` whose raw value (the text as typed, before it becomes a ``Path`` or a list) is checked first."""
    if getattr(param, "_morph_text_checked", False):
        return
    process_value = param.process_value

    def process_checked(ctx, value):
        _check_value(param, value)
        return process_value(ctx, value)

    param.process_value = process_checked
    param._morph_text_checked = True


def check_command_text(command) -> None:
    """Make ``command`` (and, for a group, every command under it) check its text parameters."""
    for sub in getattr(command, "commands", {}).values():
        check_command_text(sub)
    for param in getattr(command, "params", []):
        if is_text_parameter(param):
            _checked(param)


class CheckedTextGroup(TyperGroup):
    """The app's root group: the command it resolves checks its text values (:func:`check_command_text`)."""

    def resolve_command(self, ctx, args):
        name, command, rest = super().resolve_command(ctx, args)
        if command is not None:
            check_command_text(command)
        return name, command, rest
