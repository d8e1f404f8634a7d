"""Prompts files for ``morph batch``: one row per object to generate.

Three formats, chosen by the file's suffix:

* ``.txt`` (or any other suffix): one prompt a line; blank lines and lines starting with ``#``
  are ignored.
* ``.csv``: a header row with a ``prompt`` column; every other column is a per-row override.
  An empty cell means "no override for this row".
* ``.jsonl``: one JSON object a line with a ``"prompt"`` key; every other key is an override.
  Nested objects flatten into dotted keys (``{"optim": {"iterations": 3}}`` is
  ``optim.iterations=3``); ``"overrides": {...}`` is accepted as an explicit container.

Override keys are config keys (``sds.cfg_scale``, ``geometry.path``) or the shorthands in
:data:`morph.config.shorthands.SHORTHANDS` (``geometry``, ``seed`` …). A key that is neither is an error raised while the
file is read — before any row runs — naming the key, its line and the closest shorthand.

Prompts and text values are taken literally (:mod:`morph.config.text`): ``{prompt}``, ``${…}``,
``#`` inside a prompt, ``:`` and brackets reach the text encoder as written; a control character
(ESC, BEL, U+0001 …; tab is allowed) is an error naming its line, character and code point.
Rows with the same prompt and the same overrides but no seed of their own would make the same
asset twice: :func:`duplicate_rows` finds them, and ``morph batch`` warns.

A row's *index* counts prompts (not lines) from 0, so comments and blank lines can be added to a
file without renaming its run folders. The folder name is ``<index>-<prompt slug>``.
"""

from __future__ import annotations

import csv
import difflib
import json
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path

from ..config.shorthands import SHORTHANDS
from ..config.text import check_text
from ..dotlist import yaml_quote
from ..errors import ConfigError

__all__ = ["BatchRow", "read_prompts", "slugify", "yaml_quote", "duplicate_rows",
           "duplicates_warning"]

#: keys batch sets itself for every row; a prompts file may not override them
_RESERVED = ("run.prompt", "run.output")

_SLUG_LENGTH = 40


@dataclass(frozen=True)
class BatchRow:
    """One prompt of a batch and its overrides.

    ``overrides``: config key (dotted, shorthands already expanded) -> value as dotlist text, i.e.
    what one would type after ``KEY=`` on the command line (a CSV cell as written; a JSON value
    encoded so that its type survives); applied above the batch-wide configuration.
    ``source``: ``"file:line"`` where the row was read, for error messages.
    """

    index: int
    prompt: str
    overrides: dict = field(default_factory=dict)
    source: str = ""
    width: int = 4  # digits of the index in folder names (grows for batches of 10 000+ rows)

    @property
    def name(self) -> str:
        """Stable folder name, e.g. ``0003-an-old-sea-captain``."""
        return f"{self.index:0{self.width}d}-{slugify(self.prompt)}"


def slugify(text: str, max_length: int = _SLUG_LENGTH) -> str:
    """ASCII, lowercase, dash-separated; ``"prompt"`` if nothing printable is left."""
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode("ascii")
    slug = re.sub(r"[^a-z0-9]+", "-", ascii_text.lower()).strip("-")
    return slug[:max_length].rstrip("-") or "prompt"


def read_prompts(path: str | Path) -> list[BatchRow]:
    """Read a prompts file (format from its suffix). Raises ``ConfigError`` for bad rows."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"prompts file {path} does not exist; pass a .txt (one prompt a line), "
                          f".csv (with a 'prompt' column) or .jsonl file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"prompts file {path} is not UTF-8 text (undecodable byte at offset {exc.start}; is it "
                          f"a binary file?): save it as UTF-8 .txt, .csv or .jsonl") from exc
    if "\x00" in text:
        raise ConfigError(f"prompts file {path} holds NUL bytes, so it is a binary file, not a prompts file: "
                          f"pass a UTF-8 .txt, .csv or .jsonl file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        items = _read_csv(text, path)
    elif suffix in (".jsonl", ".ndjson"):
        items = _read_jsonl(text, path)
    else:
        items = _read_text(text, path)
    if not items:
        raise ConfigError(f"prompts file {path} holds no prompts")
    for prompt, overrides, source in items:  # before OUT_DIR is made: a bad file leaves nothing behind
        check_text(prompt, f"{source}: the prompt")
        for key, value in overrides.items():
            check_text(str(value), f"{source}: {key}")
    width = max(4, len(str(len(items) - 1)))
    return [BatchRow(index, prompt, overrides, source, width)
            for index, (prompt, overrides, source) in enumerate(items)]


def _read_text(text: str, path: Path) -> list[tuple[str, dict, str]]:
    items = []
    for number, line in enumerate(text.splitlines(), start=1):
        prompt = line.strip()
        if prompt and not prompt.startswith("#"):
            items.append((prompt, {}, f"{path}:{number}"))
    return items


def _read_csv(text: str, path: Path) -> list[tuple[str, dict, str]]:
    reader = csv.DictReader(text.splitlines())
    columns = [c.strip() for c in (reader.fieldnames or [])]
    if "prompt" not in columns:
        raise ConfigError(f"prompts file {path}: the CSV header {columns} has no 'prompt' column; "
                          f"the first line must name the columns, e.g. prompt,geometry,seed")
    items = []
    for row in reader:
        source = f"{path}:{reader.line_num}"
        cells = {(k or "").strip(): (v or "").strip() for k, v in row.items() if k is not None}
        if None in row:
            raise ConfigError(f"{source}: more cells than the header has columns ({columns}); "
                              f"quote cells that contain commas")
        prompt = cells.pop("prompt")
        if not prompt:
            raise ConfigError(f"{source}: empty prompt")
        overrides = {key: value for key, value in cells.items() if value != ""}
        items.append((prompt, _expand(overrides, source), source))
    return items


def _read_jsonl(text: str, path: Path) -> list[tuple[str, dict, str]]:
    items = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        source = f"{path}:{number}"
        try:
            obj = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{source}: not valid JSON ({exc.msg}); each line must be one object "
                              f'such as {{"prompt": "a knight", "seed": 3}}') from exc
        if not isinstance(obj, dict) or not isinstance(obj.get("prompt"), str) or not obj["prompt"].strip():
            raise ConfigError(f'{source}: each line must be an object with a non-empty "prompt" string')
        prompt = obj.pop("prompt").strip()
        nested = obj.pop("overrides", {})
        if not isinstance(nested, dict):
            raise ConfigError(f'{source}: "overrides" must be an object of config keys, not {nested!r}')
        flat = {key: _dotlist_value(value) for key, value in {**_flatten(obj), **_flatten(nested)}.items()}
        items.append((prompt, _expand(flat, source), source))
    return items


def _flatten(obj: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in obj.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _dotlist_value(value) -> str:
    """A JSON value as dotlist (YAML) text; JSON's own syntax is YAML flow syntax for the rest."""
    return yaml_quote(value) if isinstance(value, str) else json.dumps(value)


def _expand(overrides: dict, source: str) -> dict:
    """Shorthands -> config keys; reject keys that are neither."""
    expanded = {}
    for key, value in overrides.items():
        if key in SHORTHANDS:
            key = SHORTHANDS[key]
        elif "." not in key:
            hint = difflib.get_close_matches(key, list(SHORTHANDS), n=1, cutoff=0.6)
            raise ConfigError(f"{source}: unknown column {key!r}"
                              + (f"; did you mean {hint[0]!r}?" if hint else "")
                              + f" (use a config key such as sds.cfg_scale or one of {', '.join(SHORTHANDS)})")
        if key in _RESERVED:
            raise ConfigError(f"{source}: {key} is set by morph batch for every row "
                              f"(the prompt column and -o OUT_DIR); remove that column")
        expanded[key] = value
    return expanded


def duplicate_rows(rows: list[BatchRow]) -> list[list[BatchRow]]:
    """Groups (2 rows or more) with the same prompt and overrides and no ``run.seed`` of their own.

    Such rows get the same seed, so they make the same asset twice under two folder names.
    """
    groups: dict[tuple, list[BatchRow]] = {}
    for row in rows:
        if "run.seed" in row.overrides:
            continue
        groups.setdefault((row.prompt, tuple(sorted(row.overrides.items()))), []).append(row)
    return [group for group in groups.values() if len(group) > 1]


def duplicates_warning(path: str | Path, rows: list[BatchRow]) -> str | None:
    """One line about the rows :func:`duplicate_rows` finds, or None."""
    groups = duplicate_rows(rows)
    if not groups:
        return None
    first = groups[0]
    lines = ", ".join(row.source.rpartition(":")[2] for row in first)
    more = f" (and {len(groups) - 1} more repeated prompts)" if len(groups) > 1 else ""
    return (f"{path}: lines {lines} repeat the prompt {first[0].prompt!r} with the same settings{more}; they get the "
            f"same seed and make the same asset — give each row its own seed (a seed column or key) or remove the "
            f"copies")
