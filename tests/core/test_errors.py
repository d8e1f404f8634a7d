"""Every failure morph raises on purpose is a specific ``MorphError`` subclass (core/morph/errors.py).

The bare base class says nothing a caller can catch by kind; a new ``raise MorphError(...)`` in
the core, the CLI, a plugin or the example fails here, naming the file and line and the fix.
"""

from __future__ import annotations

import ast
from pathlib import Path

import morph.errors as errors
from tests.source_tree import ROOT, SOURCES  # the packages' folders (tests aside)


def bare_raises(path: Path, shown: str) -> list[str]:
    """``file:line`` of every ``raise MorphError(...)`` (or ``errors.MorphError(...)``) in one file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
            func = node.exc.func
            name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else None
            if name == "MorphError":
                found.append(f"{shown}:{node.lineno}: raises the bare MorphError; raise a specific subclass "
                             "from core/morph/errors.py (add one with a docstring if none fits)")
    return sorted(found, key=lambda line: int(line.split(":")[1]))


def test_no_bare_morph_error_is_raised_outside_the_hierarchy():
    found = [line for folder in SOURCES for path in sorted(folder.rglob("*.py"))
             if path != ROOT / "core/morph/errors.py"
             for line in bare_raises(path, str(path.relative_to(ROOT)))]
    assert found == [], "\n".join(found)


def test_the_scan_finds_a_bare_raise(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("from morph import errors\nfrom morph.errors import MorphError, UsageError\n"
                      "def f(x):\n    if x:\n        raise MorphError('no')\n    raise errors.MorphError('no')\n"
                      "def g():\n    raise UsageError('fine')\n")
    assert [line.split(":")[1] for line in bare_raises(source, "m.py")] == ["5", "6"]


def test_every_error_is_a_documented_morph_error():
    for name in errors.__all__:
        cls = getattr(errors, name)
        assert issubclass(cls, errors.MorphError), name
        assert (cls.__doc__ or "").strip(), f"{name} has no docstring"


def test_the_new_subclasses_keep_the_message_and_are_caught_as_morph_error():
    for cls in (errors.RunFolderError, errors.ExportError, errors.UsageError, errors.MissingDependencyError,
                errors.ExternalToolError, errors.ServiceError):
        try:
            raise cls("run folder out does not exist")
        except errors.MorphError as exc:
            assert str(exc) == "run folder out does not exist"
        # only MorphError below them: a caller's `except ValueError/OSError` sees no new failures
        assert cls.__mro__[1:] == (errors.MorphError, Exception, BaseException, object), cls
