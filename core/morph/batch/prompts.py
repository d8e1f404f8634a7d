"""Prompts files for ``morph batch`` (and ``morph eval``): one row per object to generate.

A prompts file is a prompt table (:mod:`morph.prompt_table`, README "Prompt tables") with a
``prompt`` column: one prompt a line (``.txt`` or any suffix but those below; blank lines and
lines starting with ``#`` are ignored), CSV with a header row (``.csv``; an empty cell means "no
override for this row"), one JSON object a line (``.jsonl``, ``.ndjson``) or a JSON list of such
objects (``.json``). Every other column or key is a per-row override. In JSON, nested objects
flatten into dotted keys (``{"optim": {"iterations": 3}}`` is ``optim.iterations=3``) and
``"overrides": {...}`` is accepted as an explicit container.

Override keys are config keys (``sds.cfg_scale``, ``geometry.path``) or the shorthands in
:data:`morph.config.shorthands.SHORTHANDS` (``geometry``, ``seed`` …). A key that is neither is an error raised while the
file is read — before any row runs — naming the key, its line and the closest shorthand.

Prompts and text values are taken literally (:mod:`morph.config.text`): ``{prompt}``, ``${…}``,
``#`` inside a prompt, ``:`` and brackets reach the text encoder as written; a control character
(ESC, BEL, U+0001 …; tab is allowed) is an error naming its line, character and code point.
Rows with the same prompt and the same overrides (the same seed, or none of their own) would make the same
asset twice: :func:`duplicate_rows` finds them, and ``morph batch`` warns.

A row's *index* counts prompts (not lines) from 0, so comments and blank lines can be added to a
file without renaming its run folders. The folder name is ``<index>-<prompt slug>``.
"""

from __future__ import annotations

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
from ..prompt_table import TableRow, read_table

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
    """Read a prompts file (a prompt table with a ``prompt`` column). Raises ``ConfigError`` for bad rows."""
    path = Path(path)
    items = [_item(row) for row in read_table(path, ("prompt",), "prompts file", example="prompt,geometry,seed")]
    for prompt, overrides, source in items:  # before OUT_DIR is made: a bad file leaves nothing behind
        check_text(prompt, f"{source}: the prompt")
        for key, value in overrides.items():
            check_text(str(value), f"{source}: {key}")
    width = max(4, len(str(len(items) - 1)))
    return [BatchRow(index, prompt, overrides, source, width)
            for index, (prompt, overrides, source) in enumerate(items)]


def _item(row: TableRow) -> tuple[str, dict, str]:
    """(prompt, overrides as dotlist text with config keys, source) of one row."""
    source = row.source
    if not row.from_json:
        cells = dict(row.cells)
        prompt = cells.pop("prompt")
        if not prompt:
            raise ConfigError(f"{source}: empty prompt")
        return prompt, _expand({key: value for key, value in cells.items() if value != ""}, source), source
    obj = dict(row.cells)
    if not isinstance(obj["prompt"], str) or not obj["prompt"].strip():
        raise ConfigError(f'{source}: each row must be an object with a non-empty "prompt" string')
    prompt = obj.pop("prompt").strip()
    nested = obj.pop("overrides", {})
    if not isinstance(nested, dict):
        raise ConfigError(f'{source}: "overrides" must be an object of config keys, not {nested!r}')
    flat = {key: _dotlist_value(value) for key, value in {**_flatten(obj), **_flatten(nested)}.items()}
    return prompt, _expand(flat, source), source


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
    """Groups (2 rows or more) with the same prompt and the same overrides, a ``run.seed`` included.

    Such rows get the same seed (the batch's, or the one they both name), so they make the same
    asset twice under two folder names.
    """
    groups: dict[tuple, list[BatchRow]] = {}
    for row in rows:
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
    seed = first[0].overrides.get("run.seed")
    same = f"the same seed {seed}" if seed is not None else "the same seed"
    fix = "give each row a different seed" if seed is not None else "give each row its own seed (a seed column or key)"
    return (f"{path}: lines {lines} repeat the prompt {first[0].prompt!r} with the same settings{more}; they get "
            f"{same} and make the same asset — {fix} or remove the copies")
