"""Every text option and argument of every command refuses control characters and empty values.

The parameters are enumerated from the CLI itself (the Typer app as ``morph`` runs it), so a
command or option added later is checked here without a line of this file changing.
"""

from __future__ import annotations

from enum import Enum

import pytest
import typer.main

from morph_cli.app import app
from morph_cli.text_options import is_text_parameter, parameter_label

from .helpers import morph, one_line

_RULE = "; remove it (text may hold tabs and newlines, no other control characters)"


def _commands(command=None, path=()):
    command = command or typer.main.get_command(app)
    if hasattr(command, "commands"):
        for name, sub in sorted(command.commands.items()):
            yield from _commands(sub, (*path, name))
    else:
        yield path, command


def _text_parameters():
    return [(path, command, param) for path, command in _commands() for param in command.params
            if is_text_parameter(param)]


def _harmless(param) -> str:
    """A value the parser accepts for a required parameter: an enum option's first value, else ``x``."""
    annotation = param.type_descriptor.annotation
    return next(iter(annotation)).value if isinstance(annotation, type) and issubclass(annotation, Enum) else "x"


def _argv(path, command, tested, value):
    """``morph PATH …`` with ``value`` for ``tested`` and a harmless value for every other required parameter."""
    arguments, options = [], []
    for param in command.params:
        if param.param_type_name == "argument":
            if param is tested:
                arguments.append(value)
            elif param.required:
                arguments.append(_harmless(param))
        elif param is tested:
            options += [param.opts[0], value]
        elif param.required:
            options += [param.opts[0], _harmless(param)]
    return [*path, *options, *arguments]


_CASES = _text_parameters()
_IDS = [f"{' '.join(path)} {parameter_label(param)}" for path, _, param in _CASES]


def test_the_enumeration_holds_the_free_text_options_of_the_audit():
    named = {(" ".join(path), parameter_label(param)) for path, _, param in _CASES}
    assert {("vrm", "--author"), ("eval", "--name"), ("prior build", "--name"), ("eval", "--baseline"),
            ("run", "--prompt"), ("score", "--prompt"), ("animate", "--frames")} <= named
    assert len(named) > 60  # every str/Path option of ~20 commands, not a hand-made list


@pytest.mark.parametrize("path, command, param", _CASES, ids=_IDS)
def test_a_control_character_is_refused_before_the_command_runs(monkeypatch, capsys, tmp_path, path, command,
                                                                 param):
    monkeypatch.chdir(tmp_path)
    code = morph(monkeypatch, *_argv(path, command, param, "a\x1b[2Jb"))
    captured = capsys.readouterr()
    assert code == 1, captured
    assert one_line(captured.err) == (f"error: {parameter_label(param)} holds the control character U+001B (ESC) "
                                      f"at character 2{_RULE}")
    assert "\x1b" not in captured.out + captured.err  # the sequence never reaches the terminal
    assert list(tmp_path.iterdir()) == []  # nothing was written


@pytest.mark.parametrize("path, command, param", _CASES, ids=_IDS)
def test_an_empty_value_is_refused_in_one_line(monkeypatch, capsys, tmp_path, path, command, param):
    monkeypatch.chdir(tmp_path)
    code = morph(monkeypatch, *_argv(path, command, param, " "))
    captured = capsys.readouterr()
    assert code == 1, captured
    err = captured.err.strip()
    assert "\n" not in one_line(err) and err.startswith(f"error: {parameter_label(param)} is empty; give a value")
    assert list(tmp_path.iterdir()) == []


def test_the_messages_a_user_sees(monkeypatch, capsys, tmp_path):
    cases = [(["vrm", "run", "-o", "a.vrm", "--author", "me\x1b[2J"],
              f"error: --author holds the control character U+001B (ESC) at character 3{_RULE}"),
             (["vrm", "run", "-o", "a.vrm", "--author", ""],
              "error: --author is empty; give a value, or leave --author out"),
             (["eval", "-o", "out", "--name", ""],
              "error: --name is empty; give a value, or leave --name out for its default (morph)"),
             (["eval", "-o", "out", "--baseline", "dreamfusion=\x07dir"],
              f"error: --baseline: dreamfusion holds the control character U+0007 (BEL) at character 1{_RULE}"),
             (["prior", "build", "shapes", "-o", "p.safetensors", "--name", "\x9b"],
              f"error: --name holds the control character U+009B (a C1 control) at character 1{_RULE}"),
             (["render", ""], "error: RUN is empty; give a value")]
    monkeypatch.chdir(tmp_path)
    for args, message in cases:
        assert morph(monkeypatch, *args) == 1
        assert one_line(capsys.readouterr().err) == message
