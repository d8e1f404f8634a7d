"""Sphinx configuration of morph's documentation site.

Built with ``sphinx-build -W --keep-going -b html docs docs/_build/html`` (the README's docs
command): ``-W`` turns every warning — a link to a missing page or heading, a page in no table of
contents, a bad cross-reference — into a failed build, so the site cannot rot quietly.

Sphinx + MyST (Markdown) + furo, as nerfstudio's site: the pages stay plain Markdown that GitHub
also renders, MyST resolves ``page.md#heading`` links and reports the broken ones, and Sphinx is
actively released (MkDocs 1.x has had no release since 2024).
"""

from __future__ import annotations

project = "morph"
author = "the morph developers"
copyright = "the morph developers, Apache-2.0"

extensions = ["myst_parser", "sphinx_copybutton"]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "architecture-graph.txt"]

# Headings down to ### get anchors, so ``guides/files.md#one-writer-per-folder`` links resolve and a
# link to a missing heading is a warning (myst.xref_missing), which -W makes an error.
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence", "deflist"]
# Links to files outside docs/ (source files, examples) are not pages; they point at the repository.
myst_url_schemes = ["http", "https", "mailto"]

html_theme = "furo"
html_title = "morph"
html_static_path: list[str] = []
copybutton_prompt_text = r"\$ "
copybutton_prompt_is_regexp = True
