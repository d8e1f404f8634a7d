"""Writing values into ``KEY=VALUE`` overrides (omegaconf dotlists, whose values are YAML)."""

from __future__ import annotations

__all__ = ["yaml_quote"]


def yaml_quote(text: str) -> str:
    """Free text as a single-quoted YAML scalar, so values like 'a: b' or '1e3' stay strings."""
    return "'" + text.replace("'", "''") + "'"
