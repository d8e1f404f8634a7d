"""How a config key is declared, read and described (omegaconf): the mechanism every section uses.

A section is a dataclass declared beside the code it configures (``morph.render.config``,
``morph.sds.config``, ``morph.run.config``, a plugin's ``Config``), and declares its fields with
this room; the run composes the core sections above them (``morph.run.config.CoreConfig``) and
resolves a config from its layers there: :func:`morph.run.resolve_config`, the one typed entry,
and :func:`morph.run.section_config`, the typed read. That is why this room holds no section.

Modules, each small:

* :mod:`~morph.config.fields` — ``setting(...)``: a field's default with its range and example;
  ``StrEnum``, the base of every enumerated setting; ``MAX_IMAGE_SIDE``;
* :mod:`~morph.config.sections` — the plugin sections (``PLUGIN_SECTIONS``, ``DEFAULT_PLUGINS``),
  each section's dataclass in a resolved config, and the one way to build a plugin:
  ``create_plugin`` (from a config), ``default_plugin`` (from its defaults), ``plugin_config``;
* :mod:`~morph.config.text` — text values are literal (no interpolation, no YAML on the command
  line); ``values_layer``, typed values as a layer;
* :mod:`~morph.config.files` — config files (``extends:``), ``to_yaml``, and ``recorded_value``,
  a value of a run's recorded ``config.yaml``;
* :mod:`~morph.config.checks` — the declared ranges, checked over a resolved config's sections;
* :mod:`~morph.config.describe` — each key's description, read from the dataclasses' comments;
* :mod:`~morph.config.shorthands` — the command line's shorthands (``--geom``, ``--seed``, …).

Names are re-exported lazily, so that ``from morph.config.fields import setting`` in a section
module imports nothing else.
"""

from __future__ import annotations

from ..lazy import attach

_EXPORTS = {
    **{name: "morph.config.sections" for name in (
        "PLUGIN_SECTIONS", "DEFAULT_PLUGINS", "OPTIONAL_SECTIONS", "section_classes", "plugin_config", "create_plugin",
        "default_plugin")},
    **{name: "morph.config.files" for name in ("load_config_file", "to_yaml", "recorded_value")},
    **{name: "morph.config.checks" for name in ("check_ranges",)},
    **{name: "morph.config.fields" for name in ("setting", "StrEnum", "MAX_IMAGE_SIDE")},
    **{name: "morph.config.describe" for name in ("describe_yaml", "field_descriptions", "config_descriptions",
                                                   "missing_descriptions")},
    **{name: "morph.config.text" for name in ("check_text", "read_yaml_literal", "literal_layer", "values_layer",
                                               "escape_interpolation", "load_yaml_text")},
    **{name: "morph.config.shorthands" for name in ("SHORTHANDS", "PLUGIN_FLAGS", "PROMPT_COLUMNS",
                                                     "shorthand_values")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
