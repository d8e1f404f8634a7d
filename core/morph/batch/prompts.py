"""Prompts files for ``morph batch`` (and ``morph eval``): one row per object to generate.

A prompts file is a prompt table (:mod:`morph.prompt_table`, README "Prompt tables") with a
``prompt`` column: one prompt a line (``.txt`` or any suffix but those below; blank lines and
lines starting with ``#`` are ignored), CSV with a header row (``.csv``; an empty cell means "no
override for this row"), one JSON object a line (``.jsonl``, ``.ndjson``) or a JSON list of such
objects (``.json``). Every other column or key is a per-row override. In JSON, nested objects
flatten into dotted keys (``{"optim": {"iterations": 3}}`` is ``optim.iterations=3``) and
``"overrides": {...}`` is accepted as an explicit container.

Override keys are config keys (``sds.cfg_scale``, ``geometry.path``) or the shorthands in
:data:`morph.config.shorthands.PROMPT_COLUMNS` (``geometry``, ``seed`` …). A key that is neither is an error raised while
the file is read — before any row runs — naming the key, its line and the closest shorthand. A CSV cell is text as one
would type it after ``KEY=``; a JSON value keeps its JSON type (a JSON ``null`` is no override, as an empty cell).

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

from ..config.shorthands import PROMPT_COLUMNS
from ..config.text import check_text
from ..errors import ConfigError
from ..prompt_table import TableRow, read_table

__all__ = ["BatchRow", "read_prompts", "slugify", "duplicate_rows", "duplicates_warning"]

#: keys batch sets itself for every row; a prompts file may not override them
_RESERVED = ("run.prompt", "run.output")

_SLUG_LENGTH = 40


@dataclass(frozen=True)
class BatchRow:
    """One prompt of a batch and its overrides, keyed by config key (dotted, shorthands expanded).

    ``overrides``: a text row's (CSV) cells as dotlist text, what one would type after ``KEY=`` on
    the command line. ``values``: a JSON row's values as JSON typed them (``3``, ``"1e3"``,
    ``[1, 2]``), entering the config typed (``resolve_config(values=...)``). A row has one or the
    other; both apply above the batch-wide configuration.
    ``source``: ``"file:line"`` where the row was read, for error messages.
    """

    index: int
    prompt: str
    overrides: dict = field(default_factory=dict)
    source: str = ""
    width: int = 4  # digits of the index in folder names (grows for batches of 10 000+ rows)
    values: dict = field(default_factory=dict)

    @property
    def settings(self) -> dict:
        """Every key the row sets -> its value (text or typed), e.g. for ``run.seed``."""
        return {**self.overrides, **self.values}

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
    for prompt, settings, _, source in items:  # before OUT_DIR is made: a bad file leaves nothing behind
        check_text(prompt, f"{source}: the prompt")
        for key, value in settings.items():
            if isinstance(value, str):
                check_text(value, f"{source}: {key}")
    width = max(4, len(str(len(items) - 1)))
    return [BatchRow(index, prompt, settings if not typed else {}, source, width, settings if typed else {})
            for index, (prompt, settings, typed, source) in enumerate(items)]


def _item(row: TableRow) -> tuple[str, dict, bool, str]:
    """(prompt, settings with config keys, whether they are typed (JSON) rather than dotlist text, source)."""
    source = row.source
    if not row.from_json:
        cells = dict(row.cells)
        prompt = cells.pop("prompt")
        if not prompt:
            raise ConfigError(f"{source}: empty prompt")
        return prompt, _expand({key: value for key, value in cells.items() if value != ""}, source), False, source
    obj = dict(row.cells)
    if not isinstance(obj["prompt"], str) or not obj["prompt"].strip():
        raise ConfigError(f'{source}: each row must be an object with a non-empty "prompt" string')
    prompt = obj.pop("prompt").strip()
    nested = obj.pop("overrides", {})
    if not isinstance(nested, dict):
        raise ConfigError(f'{source}: "overrides" must be an object of config keys, not {nested!r}')
    flat = {key: value for key, value in {**_flatten(obj), **_flatten(nested)}.items() if value is not None}
    return prompt, _expand(flat, source), True, source


def _flatten(obj: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in obj.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _expand(overrides: dict, source: str) -> dict:
    """Shorthands -> config keys; reject keys that are neither."""
    expanded = {}
    for key, value in overrides.items():
        if key in PROMPT_COLUMNS:
            key = PROMPT_COLUMNS[key]
        elif "." not in key:
            hint = difflib.get_close_matches(key, list(PROMPT_COLUMNS), n=1, cutoff=0.6)
            raise ConfigError(f"{source}: unknown column {key!r}"
                              + (f"; did you mean {hint[0]!r}?" if hint else "")
                              + f" (use a config key such as sds.cfg_scale or one of {', '.join(PROMPT_COLUMNS)})")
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
        settings = json.dumps(row.settings, sort_keys=True, default=str)  # JSON lists are not hashable
        groups.setdefault((row.prompt, settings), []).append(row)
    return [group for group in groups.values() if len(group) > 1]


def duplicates_warning(path: str | Path, rows: list[BatchRow]) -> str | None:
    """One line about the rows :func:`duplicate_rows` finds, or None."""
    groups = duplicate_rows(rows)
    if not groups:
        return None
    first = groups[0]
    lines = ", ".join(row.source.rpartition(":")[2] for row in first)
    more = f" (and {len(groups) - 1} more repeated prompts)" if len(groups) > 1 else ""
    seed = first[0].settings.get("run.seed")
    same = f"the same seed {seed}" if seed is not None else "the same seed"
    fix = "give each row a different seed" if seed is not None else "give each row its own seed (a seed column or key)"
    return (f"{path}: lines {lines} repeat the prompt {first[0].prompt!r} with the same settings{more}; they get "
            f"{same} and make the same asset — {fix} or remove the copies")
