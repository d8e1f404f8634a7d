"""Text values are text: what a user types as a prompt, template or path reaches the run as typed.

omegaconf gives every string two meanings morph does not want: ``${…}`` is an interpolation
(``-p '${oc.env:HOME}'`` would send the home folder's path to the text encoder) and a
``KEY=VALUE`` override's value is YAML (``run.prompt_template={prompt}, studio lighting`` would be
a flow mapping, ``[`` a parse error, ``#`` a comment). The rules, applied where values enter
(:func:`morph.run.resolve_config`, the batch prompts reader):

* **No interpolation, anywhere.** Every string of every layer (command line, ``--config`` file,
  a run's own ``config.yaml`` on ``--resume``) is stored with its ``${`` escaped
  (:func:`escape_interpolation`), so reading it gives the literal text. morph's configs do not
  use interpolation, so nothing is lost; written files (``config.yaml``, the checkpoint's copy)
  hold the literal text and are read back the same way (:func:`literal_layer`).
* **Text keys are not YAML on the command line.** For a key whose schema type is ``str`` (every
  prompt, template, path, model id and name) the text after ``=`` is the value, as typed; a value
  wrapped whole in one pair of quotes (``'…'`` or ``"…"``, e.g. from a shell's double quotes or
  ``sds.negative_prompt=''``) is unquoted once, YAML's way. Other keys (numbers, switches, lists)
  are read as YAML, as before.
* **Files are YAML as every YAML library writes it.** Config files and morph's own
  ``config.yaml`` are read with YAML 1.1's plain resolvers (PyYAML's ``SafeLoader``, without
  dates), not omegaconf's loader, which reads ``1e3`` as a number: ``prompt: 1e3`` as
  ``yaml.safe_dump`` writes it is the text ``1e3`` (typed keys still convert ``lr: 1e-3``).
* **Control characters are refused** (:func:`check_text`, which also refuses an empty value where
  one means nothing, such as a name on the command line): every character of Unicode category
  ``Cc`` (C0 U+0000–U+001F, DEL U+007F, C1 U+0080–U+009F) but tab and newline, which text
  encoders read as spaces. They are invisible in a terminal, ESC and C1 sequences rewrite the
  screen when a prompt is printed, and no prompt needs them; refusing (rather than stripping)
  keeps the rule that what reaches the encoder is what was typed.

omegaconf has no per-node switch to turn interpolation off, and no YAML mode that leaves a value
alone, which is why this module exists.
"""

from __future__ import annotations

import json
import re
import unicodedata
from pathlib import Path
from typing import Any, Mapping

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.nodes import AnyNode, EnumNode, StringNode

from ..errors import ConfigError, ControlCharacterError, EmptyValueError

__all__ = ["check_text", "escape_interpolation", "literal_layer", "values_layer", "split_dotlist", "dotlist_layer",
           "unquote", "is_text_key", "load_yaml_text", "read_yaml_literal"]

#: control characters text values may hold: whitespace to a tokenizer
ALLOWED_CONTROL = frozenset("\t\n")

_C0 = ("NUL SOH STX ETX EOT ENQ ACK BEL BS HT LF VT FF CR SO SI DLE DC1 DC2 DC3 DC4 NAK SYN ETB CAN EM SUB ESC "
       "FS GS RS US").split()
_INTERPOLATION = re.compile(r"(\\*)\$\{")


def _character_name(char: str) -> str:
    code = ord(char)
    if code < 32:
        return _C0[code]
    return "DEL" if code == 0x7F else "a C1 control"


def check_text(value: str, what: str, empty_hint: str | None = None) -> str:
    """``value`` when it holds no control character but tab and newline; else ``ControlCharacterError``.

    ``what`` names the value in the message (``"command-line overrides: run.prompt"``); the
    position counts characters from 1. ``empty_hint``: where an empty value (or one of spaces
    only) means nothing, say so: it is refused (``EmptyValueError``) with this fix.
    """
    if empty_hint is not None and not value.strip():
        raise EmptyValueError(f"{what} is empty; {empty_hint}")
    for index, char in enumerate(value):
        if char not in ALLOWED_CONTROL and unicodedata.category(char) == "Cc":
            raise ControlCharacterError(
                f"{what} holds the control character U+{ord(char):04X} ({_character_name(char)}) at character "
                f"{index + 1}; remove it (text may hold tabs and newlines, no other control characters)")
    return value


def escape_interpolation(text: str) -> str:
    """``text`` as an omegaconf string that reads back as ``text`` (every ``${`` escaped, backslashes kept)."""
    return _INTERPOLATION.sub(lambda m: "\\" * (2 * len(m.group(1)) + 1) + "${", text)


def literal_layer(layer: Any, where: str) -> Any:
    """``layer`` (DictConfig/ListConfig) with every string checked (:func:`check_text`) and made literal.

    ``where`` names the layer in messages (``"config file a.yaml"``). Changes ``layer`` in place
    and returns it.
    """
    def walk(node: Any, prefix: str) -> None:
        keys = list(node.keys()) if isinstance(node, DictConfig) else range(len(node))
        for key in keys:
            child = node._get_node(key)
            name = f"{prefix}{key}" if isinstance(node, DictConfig) else f"{prefix.rstrip('.')}[{key}]"
            if isinstance(child, (DictConfig, ListConfig)):
                walk(child, f"{name}.")
                continue
            raw = child._value() if child is not None else None
            if isinstance(raw, str) and raw != "???":
                check_text(raw, f"{where}: {name}")
                node[key] = escape_interpolation(raw)

    if isinstance(layer, (DictConfig, ListConfig)):
        walk(layer, "")
    return layer


def values_layer(values: Mapping[str, Any] | None, where: str = "command-line options") -> DictConfig:
    """Typed values keyed by dotted config key (``{"run.seed": 3, "run.prompt": "a captain"}``) as one layer.

    ``None`` values are left out (an option not given). Texts are checked and kept literal
    (:func:`literal_layer`); a ``Path`` becomes its text. Keys are checked when the layer is
    merged onto the schema (an unknown key is named there, with a close match).
    """
    layer = OmegaConf.create()
    for key, value in (values or {}).items():
        if value is None:
            continue
        if isinstance(value, Path):
            value = str(value)
        node = layer
        *parents, leaf = key.split(".")
        for part in parents:
            if part not in node:
                node[part] = {}
            node = node[part]
        node[leaf] = value
    return literal_layer(layer, where)


class _TextLoader(yaml.SafeLoader):
    """PyYAML's safe loader without the timestamp resolver (``prompt: 2024-01-01`` stays text)."""


_TextLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != "tag:yaml.org,2002:timestamp"]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}


def load_yaml_text(text: str, where: str = "the YAML document") -> Any:
    """A YAML document as a DictConfig/ListConfig (empty document: an empty DictConfig); see the module docstring.

    A control character (which YAML refuses anywhere) is a ``ControlCharacterError`` naming
    ``where``, the code point and its line and column.
    """
    try:
        data = yaml.load(text, Loader=_TextLoader)
    except yaml.reader.ReaderError as exc:
        position = int(exc.position)
        line = text.count("\n", 0, position) + 1
        column = position - (text.rfind("\n", 0, position) + 1) + 1
        char = chr(exc.character) if isinstance(exc.character, int) else str(exc.character)
        raise ControlCharacterError(
            f"{where} holds the control character U+{ord(char):04X} ({_character_name(char)}) at line {line}, "
            f"column {column}; remove it (text may hold tabs and newlines, no other control characters)") from None
    return OmegaConf.create({} if data is None else data)


def read_yaml_literal(text: str, where: str) -> DictConfig:
    """A YAML document morph wrote (``config.yaml``, a checkpoint's config) read with every string literal."""
    return literal_layer(load_yaml_text(text, where), where)


def split_dotlist(items: list[str], where: str = "command-line overrides") -> list[tuple[str, str]]:
    """``["a.b=c", …]`` -> ``[("a.b", "c"), …]``: split at the first ``=``; values are read by :func:`dotlist_layer`."""
    pairs = []
    for item in items:
        key, sep, raw = str(item).partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"override {item!r} is not KEY=VALUE (e.g. sds.cfg_scale=7.5)")
        pairs.append((key.strip(), raw))
    return pairs


def unquote(raw: str) -> str:
    """A text value as typed, unless wrapped whole in one pair of YAML quotes: then unquoted once."""
    if len(raw) >= 2 and raw[0] == raw[-1] == "'" and "'" not in raw[1:-1].replace("''", ""):
        return raw[1:-1].replace("''", "'")
    if len(raw) >= 2 and raw[0] == raw[-1] == '"' and '"' not in raw[1:-1].replace('\\"', ""):
        try:
            value = json.loads(raw, strict=False)  # JSON's escapes are those of YAML's double quotes
        except ValueError:
            return raw
        return value if isinstance(value, str) else raw
    return raw


def _schema_node(schema: DictConfig, key: str) -> Any:
    node: Any = schema
    for part in key.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            return None
        node = node._get_node(part)
    return node


def is_text_key(schema: DictConfig, key: str) -> bool:
    """Whether ``key`` is a ``str`` field of ``schema`` (a plugin section's ``name`` included).

    An enumerated field (a ``StrEnum``, whose member names are its values) is text too: its
    value is a member's name as typed.
    """
    node = _schema_node(schema, key)
    return isinstance(node, (StringNode, EnumNode)) or (isinstance(node, AnyNode) and isinstance(node._value(), str))


def _as_list(schema: DictConfig, key: str, value: Any) -> Any:
    """A list key given one text reads it as comma-separated items (``geometry.wear=shoes01,fedora01``;
    empty: ``[]``); any other key keeps ``value``."""
    from omegaconf import ListConfig

    if not isinstance(_schema_node(schema, key), ListConfig):
        return value
    return [part.strip() for part in (value or "").split(",") if part.strip()]


def dotlist_layer(pairs: list[tuple[str, str]], schema: DictConfig, where: str = "command-line overrides",
                  expected=None) -> DictConfig:
    """The layer of ``KEY=VALUE`` pairs: text keys literal (:func:`unquote`), the others read as YAML.

    Keys not in ``schema`` keep their text, so that merging reports them as unknown keys.
    ``expected(key)``: what a key takes, in words, for the message of an unreadable value.
    """
    try:
        from omegaconf._yaml import get_yaml_loader
    except ImportError:  # omegaconf < 2.4
        from omegaconf._utils import get_yaml_loader
    from omegaconf.errors import OmegaConfBaseException

    layer = OmegaConf.create()
    for key, raw in pairs:
        if is_text_key(schema, key) or _schema_node(schema, key) is None:
            value: Any = check_text(unquote(raw), f"{where}: {key}")
        else:
            check_text(raw, f"{where}: {key}")
            try:
                value = yaml.load(raw, Loader=get_yaml_loader())
            except yaml.YAMLError as exc:
                problem = str(getattr(exc, "problem", None) or "not readable").strip()
                hint = expected(key) if expected is not None else ""
                raise ConfigError(f"{where}: {key}={raw!r} cannot be read ({problem})"
                                  + (f"; it takes {hint}" if hint else "")) from None
            if value is None or isinstance(value, str):
                value = _as_list(schema, key, value)
            if isinstance(value, (dict, list)):
                value = literal_layer(OmegaConf.create(value), f"{where}: {key}")
        if isinstance(value, str):
            value = escape_interpolation(value)
        try:
            OmegaConf.update(layer, key, value, merge=True)
        except OmegaConfBaseException as exc:
            raise ConfigError(f"override {key}={raw!r} has a key omegaconf cannot use ({exc}); keys are dotted "
                              f"names such as sds.cfg_scale") from None
    return layer
