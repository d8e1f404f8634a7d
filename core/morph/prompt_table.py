"""Prompt tables: the one file format of ``morph batch``, ``morph eval``, ``morph score --prompts``
and ``morph score --compare``, and its one reader (README "Prompt tables").

A prompt table is rows of named columns. Each command names the columns it needs (a missing one
is an error naming the file) and says what the others mean:

==========================  ========================  ======================================
command                     needs                     other columns
==========================  ========================  ======================================
``morph batch``, ``eval``   ``prompt``                per-row config overrides
``morph score --prompts``   ``path``, ``prompt``      ignored
``morph score --compare``   ``method``, ``prompt``,   ignored
                            ``path``
==========================  ========================  ======================================

The file type comes from the suffix:

* ``.csv``: a header row naming the columns, then one row a line; cells holding a comma, a quote
  or a line break are double-quoted (``"a knight, in armour"``, ``""`` for a quote: RFC 4180, as
  spreadsheets write it; a line break inside a quoted cell reads as one space). Spaces around
  names and cells are dropped; an empty cell is no value;
  blank lines are skipped. Empty cells past the header's columns are ignored, a filled one is an
  error (an unquoted comma would otherwise cut a prompt short), and so is a quote never closed
  (it would read the rest of the file as one cell).
* ``.jsonl`` / ``.ndjson``: one JSON object a line (blank lines skipped), keys are the columns and
  values keep their JSON type.
* ``.json``: a list of such objects; a table of ``path`` and ``prompt`` may also be one object
  ``{path: prompt, …}``.
* ``.txt`` and any other suffix: where a table needs only ``prompt``, one prompt a line (spaces
  around it dropped; blank lines and lines starting with ``#`` skipped); where it needs more
  columns, the file is read as CSV.

Files are UTF-8 (a byte-order mark is skipped). Only the one-prompt-a-line form has comments:
in CSV and JSON a ``#`` is text. ``path`` cells are relative to the table's own folder. Every row
knows where it was read (``file:line``), and every error names the file and, for a row, its line.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import PromptTableError
from .input_paths import path_problem

__all__ = ["TableRow", "read_table", "table_kind", "TEXT_COLUMN"]

#: the column of the one-prompt-a-line form
TEXT_COLUMN = "prompt"

_JSONL_SUFFIXES = (".jsonl", ".ndjson")
_SPACE = re.compile(r"[ \t\n\r]*")
_LINE_BREAK = re.compile(r"[ \t]*(?:\r\n|\r|\n)[ \t]*")


@dataclass(frozen=True)
class TableRow:
    """One row of a prompt table.

    ``cells``: column -> value; text (``str``, spaces around it dropped) for CSV and one-prompt-a-
    line files, the JSON value as parsed for JSON and JSONL files (``from_json``).
    ``source``: ``"file:line"`` where the row starts, for messages.
    """

    cells: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    from_json: bool = False

    def text(self, column: str) -> str:
        """The cell of ``column`` as text ("" when empty or absent; a JSON number as written)."""
        value = self.cells.get(column)
        if value is None:
            return ""
        if isinstance(value, (dict, list)):
            raise PromptTableError(f"{self.source}: {column} must be text, not {json.dumps(value)}")
        return value.strip() if isinstance(value, str) else str(value)


def table_kind(path: Path, columns: tuple[str, ...]) -> str:
    """``"csv"``, ``"json"``, ``"jsonl"`` or ``"text"``: how a file of ``path``'s suffix is read for a
    table that needs ``columns``."""
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix == ".json":
        return "json"
    if suffix in _JSONL_SUFFIXES:
        return "jsonl"
    return "text" if tuple(columns) == (TEXT_COLUMN,) else "csv"


def read_table(path: str | Path, columns: tuple[str, ...], what: str = "prompt table",
               example: str = "") -> list[TableRow]:
    """Every row of the prompt table ``path`` (see the module docstring), in file order.

    Args:
        columns: the columns every row needs (``("prompt",)``, ``("path", "prompt")``, …); the
            table may have others, which the caller interprets.
        what: what the file is to the command, for messages ("prompts file", "comparison table").
        example: a first line (CSV header) to suggest, default the needed columns.

    Raises ``PromptTableError`` (a ``ConfigError`` and an ``InputFileError``) naming the file,
    and the line for a bad row: missing, not UTF-8 text, bad CSV or JSON, a needed column
    missing, no rows. Empty cells are the caller's to judge (an empty override is no override).
    """
    path = Path(path)
    columns = tuple(columns)
    example = example or ",".join(columns)
    kinds = _kinds_hint(columns)
    problem = path_problem(path)
    if problem:
        raise PromptTableError(f"{what} {path} {problem}; pass {kinds}")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise PromptTableError(f"{what} {path} is not UTF-8 text (undecodable byte at offset {exc.start}; is it "
                               f"a binary file?): save it as UTF-8 {kinds}") from exc
    if "\x00" in text:
        raise PromptTableError(f"{what} {path} holds NUL bytes, so it is a binary file, not a {what}: "
                               f"pass a UTF-8 {kinds}")
    kind = table_kind(path, columns)
    if kind == "csv":
        rows = _csv_rows(text, path, columns, example)
    elif kind == "jsonl":
        rows = _jsonl_rows(text, path, columns, example)
    elif kind == "json":
        rows = _json_rows(text, path, columns, example)
    else:
        rows = [TableRow({TEXT_COLUMN: line.strip()}, f"{path}:{number}")
                for number, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.strip().startswith("#")]
    if not rows:
        raise PromptTableError(f"{what} {path} holds no prompts")
    return rows


def _kinds_hint(columns: tuple[str, ...]) -> str:
    named = " and ".join(repr(c) for c in columns)
    if columns == (TEXT_COLUMN,):
        return f"a .txt (one prompt a line), .csv (with a {named} column), .jsonl or .json file"
    return f"a .csv (with {named} columns), .json or .jsonl file"


def _csv_rows(text: str, path: Path, columns: tuple[str, ...], example: str) -> list[TableRow]:
    if not text.strip():
        return []
    # newline="": the csv module sees the line breaks, so a quoted cell may hold one (RFC 4180)
    # strict: a quote left open is an error, not a cell running on to the end of the file
    reader = csv.DictReader(io.StringIO(text, newline=""), strict=True)
    end = 0
    try:
        names = [(name or "").strip() for name in (reader.fieldnames or [])]
        reader.fieldnames = names
        missing = [c for c in columns if c not in names]
        if missing:
            raise PromptTableError(f"{path}:1: the header {names} has no {', '.join(repr(c) for c in missing)} "
                                   f"column{'s' if len(missing) > 1 else ''}; the first line must name the "
                                   f"columns, e.g. {example}")
        rows, end = [], reader.line_num
        for row in reader:
            source, end = f"{path}:{_row_start(text, end, reader.line_num)}", reader.line_num
            extra = [cell for cell in (row.pop(None, None) or []) if (cell or "").strip()]
            if extra:
                raise PromptTableError(f"{source}: more cells than the header has columns ({names}); "
                                       f"quote cells that contain commas")
            rows.append(TableRow({name: _one_line(cell) for name, cell in row.items()}, source))
    except csv.Error as exc:
        if "unexpected end of data" in str(exc):
            start = _row_start(text, end, len(text.splitlines()))  # line_num stays put on this error
            raise PromptTableError(f"{path}:{start}: a double quote opened on this line is never closed, so every "
                                   f"line after it would read as one cell; close the quoted cell (\"a knight, in "
                                   f"armour\"), or write a quote inside a cell as two (\"\")") from exc
        raise PromptTableError(f"{path}:{reader.line_num}: not valid CSV ({exc}); quote cells that contain "
                               f"commas or quotes (\"a knight, in armour\")") from exc
    return rows


def _one_line(cell: str | None) -> str:
    """A CSV cell as text: spaces around it dropped, a line break inside it (a quoted cell) read as one space."""
    return _LINE_BREAK.sub(" ", (cell or "").strip())


def _row_start(text: str, previous_end: int, end: int) -> int:
    """The line a CSV row starts on: the first non-blank line after the previous row's last (``end`` if none)."""
    lines = text.splitlines()
    for number in range(previous_end + 1, end + 1):
        if lines[number - 1].strip():
            return number
    return end


def _object(value: Any, source: str, columns: tuple[str, ...], example: str) -> TableRow:
    if not isinstance(value, dict):
        raise PromptTableError(f"{source}: each row must be a JSON object such as {example}, not {json.dumps(value)}")
    missing = [c for c in columns if c not in value]
    if missing:
        raise PromptTableError(f"{source}: the object has no {', '.join(json.dumps(c) for c in missing)} "
                               f"key; each row must be an object such as {example}")
    return TableRow(dict(value), source, from_json=True)


def _json_example(columns: tuple[str, ...]) -> str:
    samples = {"prompt": "a knight", "path": "runs/knight", "method": "morph"}
    return json.dumps({c: samples.get(c, "…") for c in columns}, ensure_ascii=False)


def _jsonl_rows(text: str, path: Path, columns: tuple[str, ...], example: str) -> list[TableRow]:
    example = _json_example(columns)
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        source = f"{path}:{number}"
        try:
            value = json.loads(line)
        except json.JSONDecodeError as exc:
            raise PromptTableError(f"{source}: not valid JSON ({exc.msg}); each line must be one object "
                                   f"such as {example}") from exc
        rows.append(_object(value, source, columns, example))
    return rows


def _json_rows(text: str, path: Path, columns: tuple[str, ...], example: str) -> list[TableRow]:
    example = _json_example(columns)
    mapping = columns == ("path", "prompt")
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PromptTableError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg}, column {exc.colno}); the file "
                               f"must be a list of objects such as [{example}]") from exc
    if isinstance(document, dict) and mapping:
        return [TableRow({"path": key, "prompt": value}, f"{path}:{line}", from_json=True)
                for line, key, value in _members(text)]
    if not isinstance(document, list):
        shape = "a list of objects such as [" + example + "]" + (' or one object {"path": "prompt", …}'
                                                                  if mapping else "")
        raise PromptTableError(f"{path}: the file must hold {shape}")
    return [_object(value, f"{path}:{line}", columns, example) for line, _, value in _members(text)]


def _members(text: str) -> list[tuple[int, Any, Any]]:
    """(line, key or None, value) of each member of the valid JSON list or object ``text`` holds."""
    decoder = json.JSONDecoder()
    at = _SPACE.match(text, 0).end()
    is_object = text[at] == "{"
    at += 1
    members = []
    while True:
        at = _SPACE.match(text, at).end()
        if text[at] in "]}":
            return members
        line = text.count("\n", 0, at) + 1
        key = None
        if is_object:
            key, at = decoder.raw_decode(text, at)
            at = _SPACE.match(text, at).end() + 1  # the ':'
            at = _SPACE.match(text, at).end()
        value, at = decoder.raw_decode(text, at)
        members.append((line, key, value))
        at = _SPACE.match(text, at).end()
        if text[at] == ",":
            at += 1
