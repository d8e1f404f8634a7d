"""One-line descriptions of config keys, read from the comments of the config dataclasses.

A field is described by the comment at the end of its line or, failing that, by the comment
lines right above it (``#:`` or ``#``), the way the config dataclasses are written::

    @dataclass
    class OptimConfig:
        iterations: int = 7000  # optimisation steps
        # learning rate of the shape coefficients z
        lr_coefficients: float = 0.01

``morph run --print-config --describe`` and ``morph list-plugins NAME`` print the YAML with these
as comments, followed by the field's range (:func:`morph.config.fields.setting`) or, for an
enumerated field, its choices; ``tests/core/test_config_describe.py`` fails when a key has none.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import io
import re
import textwrap
import tokenize
import typing
from typing import Any

from omegaconf import DictConfig, OmegaConf

from .fields import choices, value_range
from .sections import PLUGIN_SECTIONS, section_classes
from .wear import WearConfig

__all__ = ["field_descriptions", "field_notes", "config_descriptions", "describe_yaml", "missing_descriptions"]

_FIELD = re.compile(r"^(\w+)\s*:")


@functools.lru_cache(maxsize=None)
def field_descriptions(cls: type) -> dict[str, str]:
    """field name -> description (comments joined into one line) of one config dataclass.

    Fields inherited from a base dataclass get the base's description unless redefined.
    """
    out: dict[str, str] = {}
    for base in reversed(cls.__mro__[1:]):
        if dataclasses.is_dataclass(base):
            out.update(_own_descriptions(base))
    return {**out, **_own_descriptions(cls)}


@functools.lru_cache(maxsize=None)
def field_notes(cls: type) -> dict[str, str]:
    """field name -> what values it takes, for the fields that say: ``range: at least 1``, ``one of: auto, reference``."""
    try:
        hints = typing.get_type_hints(cls)
    except Exception:  # an annotation that does not resolve here: ranges only
        hints = {}
    out: dict[str, str] = {}
    for field in dataclasses.fields(cls):
        bounds, values = value_range(field), choices(hints.get(field.name))
        if bounds is not None:
            out[field.name] = f"range: {bounds.words()}"
        elif values is not None:
            out[field.name] = f"one of: {', '.join(values)}"
    return out


def _with_notes(cls: type) -> dict[str, str]:
    """Descriptions of ``cls``'s fields, each followed by its note (:func:`field_notes`) in parentheses."""
    notes = field_notes(cls)
    return {key: f"{text} ({notes[key]})" if key in notes else text for key, text in field_descriptions(cls).items()}


def _own_descriptions(cls: type) -> dict[str, str]:
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    comments: dict[int, str] = {}  # line number -> comment text
    code_lines: set[int] = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            comments[token.start[0]] = token.string.lstrip("#:").strip()
        elif token.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                                tokenize.ENDMARKER):
            code_lines.add(token.start[0])
    lines = source.splitlines()
    body_indent = None
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    for number, line in enumerate(lines, start=1):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        match = _FIELD.match(stripped)
        if not match or match.group(1) not in names or number not in code_lines:
            continue
        if body_indent is None:
            body_indent = indent
        if indent != body_indent:
            continue  # a nested class's field of the same name
        if number in comments:
            out[match.group(1)] = comments[number]
            continue
        above, previous = [], number - 1
        while previous in comments and previous not in code_lines:
            above.insert(0, comments[previous])
            previous -= 1
        if above:
            out[match.group(1)] = " ".join(above)
    return out


def config_descriptions(config: DictConfig) -> dict[str, str]:
    """``section.key`` -> description for every key of a resolved run config (its nodes carry their dataclasses)."""
    out: dict[str, str] = {}
    for section, cls in section_classes(config).items():
        for key, text in _with_notes(cls).items():
            out[f"{section}.{key}"] = text
        if section in PLUGIN_SECTIONS:
            kind = PLUGIN_SECTIONS[section]
            out[f"{section}.name"] = f"the {kind} plugin (`morph list-plugins --kind {kind}`)"
        if section == "geometry":  # the layer keys every geometry section has (morph.config.wear)
            for key, text in _with_notes(WearConfig).items():
                out.setdefault(f"geometry.{key}", text)
    return out


def _annotate(yaml_text: str, descriptions: dict[str, str]) -> str:
    """Append ``  # description`` to every ``key:`` line of block-style YAML (paths by indentation)."""
    stack: list[tuple[int, str]] = []
    lines = yaml_text.splitlines()
    out = []
    for number, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        key, sep, value = stripped.partition(":")
        if not sep or stripped.startswith(("-", "#", "'", '"')) or not re.fullmatch(r"[\w.-]+", key):
            out.append(line)
            continue
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, key))
        text = descriptions.get(".".join(k for _, k in stack))
        following = lines[number + 1] if number + 1 < len(lines) else ""
        continued = value.strip() and len(following) - len(following.lstrip()) > indent \
            and not following.lstrip().startswith("-")
        if text and continued:  # a long value folded over several lines: the comment goes above
            out += [f"{' ' * indent}# {text}", line]
        else:
            out.append(f"{line}  # {text}" if text else line)
    return "\n".join(out) + "\n"


def describe_yaml(config: DictConfig | type, descriptions: dict[str, str] | None = None) -> str:
    """YAML of a resolved run config (or of one config dataclass's defaults) with each key's description."""
    if isinstance(config, type):
        descriptions = {**_with_notes(config), **(descriptions or {})}
        config = OmegaConf.structured(config)
    elif descriptions is None:
        descriptions = config_descriptions(config)
    return _annotate(OmegaConf.to_yaml(config, resolve=True), descriptions)


def missing_descriptions(config: DictConfig) -> list[str]:
    """Every key (``section.key``) of a resolved config without a description."""
    descriptions = config_descriptions(config)
    keys: list[str] = []

    def walk(node: Any, prefix: str) -> None:
        for key in node.keys():
            full = f"{prefix}{key}"
            child = node._get_node(key)
            if isinstance(child, DictConfig) and prefix:
                continue  # a nested mapping value (e.g. a dict-typed field) is described by its key
            if isinstance(child, DictConfig):
                walk(child, full + ".")
            else:
                keys.append(full)

    walk(config, "")
    return [key for key in keys if key not in descriptions]
