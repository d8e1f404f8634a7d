"""The command reference of the docs site, generated from the commands' own help.

``python -m morph_cli.reference --write`` replaces the text between the
``<!-- cli-reference:start -->`` and ``<!-- cli-reference:end -->`` markers of
:data:`REFERENCE_PAGE` (``docs/reference/cli.md``; another file may be named after ``--write``);
a test checks that the page matches, so the reference cannot drift from ``morph --help``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer.main

START, END = "<!-- cli-reference:start -->", "<!-- cli-reference:end -->"
#: The page that holds the reference, relative to the repository root.
REFERENCE_PAGE = Path("docs") / "reference" / "cli.md"


def _param_line(param) -> str:
    if param.param_type_name == "argument":
        name = (param.metavar or param.name).upper()
        suffix = "..." if param.nargs == -1 else ""
        return f"- `{name}{suffix}`" + (f": {param.help}" if getattr(param, "help", None) else "")
    flags = ", ".join(f"`{opt}`" for opt in param.opts + param.secondary_opts)
    text = f"- {flags}"
    if getattr(param, "help", None):
        text += f": {param.help}"
    if not getattr(param, "is_flag", False) and param.default not in (None, (), [], False) and not callable(param.default):
        text += f" (default: `{param.default}`)"
    return text


def _walk(command, path: list[str]) -> list[str]:
    """Markdown for a command, or for every command of a group (Typer vendors click: duck-typed)."""
    lines: list[str] = []
    if hasattr(command, "commands"):
        for name in sorted(command.commands):
            sub = command.commands[name]
            if not sub.hidden:
                lines += _walk(sub, path + [name])
        return lines
    lines.append(f"## `{' '.join(path)}`\n")
    lines.append((command.help or "").strip().split("\n\n")[0] + "\n")
    params = [p for p in command.params if not getattr(p, "hidden", False) and p.name != "help"]
    lines += [_param_line(p) for p in params]
    lines.append("")
    return lines


def render_reference() -> str:
    from .app import app

    command = typer.main.get_command(app)
    return "\n".join([START, "", *_walk(command, ["morph"]), END])


def update_file(path: Path) -> bool:
    """Rewrite the reference block in ``path``; returns True when the file changed."""
    text = path.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{path} has no {START} … {END} block")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    new = head + render_reference() + tail
    changed = new != text
    if changed:
        path.write_text(new)
    return changed


if __name__ == "__main__":
    if len(sys.argv) in (2, 3) and sys.argv[1] == "--write":
        target = Path(sys.argv[2]) if len(sys.argv) == 3 else Path(__file__).resolve().parents[2] / REFERENCE_PAGE
        print("updated" if update_file(target) else "unchanged")
    else:
        print(render_reference())
