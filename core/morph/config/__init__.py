"""Layered configuration (omegaconf): the one way a config is resolved, read and turned into plugins.

Modules, each small:

* :mod:`~morph.config.schema` — the core sections (``CoreConfig``) and the plugin sections;
* :mod:`~morph.config.resolve` — the layers (defaults < plugin ``Config`` < ``--config`` file <
  command line), ``section_config`` (a section as its typed dataclass) and ``create_plugin``;
* :mod:`~morph.config.fields` — ``setting(...)``: a field's default with its range and example;
* :mod:`~morph.config.checks` — range checks of a resolved config, read from the fields' metadata;
* :mod:`~morph.config.text` — text values are literal (no interpolation, no YAML on the command line);
* :mod:`~morph.config.describe` — each key's description, read from the dataclasses' comments;
* :mod:`~morph.config.shorthands` — the command line's shorthands (``--geom``, ``--seed``, …).

Names are re-exported lazily: the section dataclasses (``morph.run.config`` …) import
:mod:`morph.config.fields` while :mod:`morph.config.schema` imports them.
"""

from __future__ import annotations

from ..lazy import attach

_EXPORTS = {
    **{name: "morph.config.resolve" for name in (
        "resolve_config", "values_layer", "load_config_file", "plugin_config", "section_config", "recorded_value", "create_plugin",
        "default_plugin", "to_yaml")},
    **{name: "morph.config.schema" for name in ("CoreConfig", "PLUGIN_SECTIONS", "DEFAULT_PLUGINS",
                                                 "OPTIONAL_SECTIONS")},
    **{name: "morph.config.checks" for name in ("check_values",)},
    **{name: "morph.config.fields" for name in ("setting", "StrEnum", "MAX_IMAGE_SIDE")},
    **{name: "morph.config.describe" for name in ("describe_yaml", "field_descriptions", "config_descriptions",
                                                   "missing_descriptions")},
    **{name: "morph.config.text" for name in ("check_text", "read_yaml_literal", "literal_layer",
                                               "escape_interpolation", "load_yaml_text")},
    **{name: "morph.config.shorthands" for name in ("SHORTHANDS", "PLUGIN_FLAGS", "PROMPT_COLUMNS",
                                                     "shorthand_values")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
