"""Where the repository's packages live: the one table the tests that read source walk.

``tests/test_import_boundaries.py``, ``tests/test_import_cycles.py`` and
``tests/test_config_reads.py`` read modules with ``ast`` (nothing is imported); a package that
moves is updated here once.
"""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE, CLI = ROOT / "core/morph", ROOT / "cli/morph_cli"

#: plugin import name -> its source folder (the in-tree plugins and the example prior)
PLUGINS = {
    "morph_body": ROOT / "plugins/morph-body/morph_body",
    "morph_ictface": ROOT / "plugins/morph-ictface/morph_ictface",
    "morph_renderers": ROOT / "plugins/morph-renderers/morph_renderers",
    "morph_diffusion": ROOT / "plugins/morph-diffusion/morph_diffusion",
    "morph_metrics": ROOT / "plugins/morph-metrics/morph_metrics",
    "morph_example_prior": ROOT / "examples/morph-example-prior/morph_example_prior",
}

#: every package of the repository: the core, the CLI, the in-tree plugins and the example prior
PACKAGES = {"morph": CORE, "morph_cli": CLI, **PLUGINS}

#: the folders holding every module of the repository, tests aside (a plugin's tests live in its folder,
#: beside its package: plugins/morph-body/{morph_body, tests})
SOURCES = [CORE, CLI, *PLUGINS.values()]
