"""One way through the config: sections are read through ``section_config``, plugins built through ``create_plugin``.

A resolved config's core sections are read only through ``morph.run.section_config``.

``section_config(config, "run").output`` is the typed ``RunConfig`` value; a raw read
(``config.run.output``, ``config["sds"]``, ``OmegaConf.select(config, "run.seed")``,
``config.get("optim")``) is an untyped node that each caller would cast on its own. A run's
recorded ``config.yaml`` (read back without the schema) goes through
``morph.config.recorded_value``. This test reads every module of the core (outside the config
package), the CLI, the plugins and the example prior (``ast``, nothing is imported) and names
each raw read by file and line.

Plugins are built only in the config package: ``create_plugin(config, section)`` for a config,
``default_plugin(section, name)`` for code without one (benchmarks, ``morph prior info``); a
``get_plugin_class(...)(...)`` or ``cls(cls.Config(...))`` elsewhere fails here.
"""

from __future__ import annotations

import ast
import re

from tests.source_tree import CORE, ROOT, SOURCES

CONFIG_PACKAGE = CORE / "config"

#: the core sections (fields of morph.run.config.CoreConfig)
SECTIONS = ("run", "optim", "schedule", "sds", "camera", "shading", "appearance", "export")
#: what holds a config: ``config``, ``self.config``, ``session.config``, ``run_config``, ``base``, a call's result
_HOLDER = re.compile(r"(^|\.|_)(config|cfg)$|^(base|resolved)$")


def raw_reads(source: str) -> list[tuple[int, str]]:
    """(line, expression) of every raw read of a core section in ``source``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Attribute) and node.attr in SECTIONS and isinstance(node.ctx, ast.Load):
            if isinstance(node.value, ast.Call) or _HOLDER.search(ast.unparse(node.value)):
                found.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) and node.slice.value in SECTIONS:
            found.append((node.lineno, ast.unparse(node)))
        elif isinstance(node, ast.Call) and isinstance(node.func, (ast.Attribute, ast.Name)):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id
            texts = [a.value for a in node.args if isinstance(a, ast.Constant) and isinstance(a.value, str)]
            if (name == "get" and texts and texts[0] in SECTIONS) or \
                    (name == "select" and texts and texts[0].split(".")[0] in SECTIONS):
                found.append((node.lineno, ast.unparse(node)))
    return sorted(set(found))


def offences_outside_the_config_package(find) -> list[str]:
    """``path:line: expression`` for each hit of ``find(source)`` in every module outside the config package."""
    return [f"{path.relative_to(ROOT)}:{line}: {text}"
            for root in SOURCES for path in sorted(root.rglob("*.py")) if CONFIG_PACKAGE not in path.parents
            for line, text in find(path.read_text(encoding="utf-8"))]


def test_core_sections_are_read_through_section_config():
    offences = offences_outside_the_config_package(raw_reads)
    assert offences == [], ("read these with morph.run.section_config(config, SECTION).KEY (or, for a run's "
                            "recorded config, morph.config.recorded_value):\n" + "\n".join(offences))


def test_the_check_finds_each_kind_of_raw_read():
    source = (
        "a = config.run.objective\n"                     # attribute chain
        "b = self.config.schedule\n"                     # a whole section
        "c = int(session.config.optim.iterations)\n"     # through another object
        "d = config['sds']['cfg_scale']\n"               # subscript
        "e = OmegaConf.select(config, 'run.output')\n"   # select
        "f = record.config.get('camera')\n"              # get
        "g = resolve([]).run.seed\n"                     # a call's result
        "h = base.run.device\n"
    )
    assert [line for line, _ in raw_reads(source)] == [1, 2, 3, 4, 5, 6, 7, 8]


def test_typed_values_and_other_objects_named_like_sections_pass():
    source = (
        "from morph.config import section_config\n"
        "a = section_config(config, 'run').objective\n"
        "b = session.run.preview_every\n"                # RunSession's typed section
        "c = subprocess.run(['true'])\n"
        "d = torch.optim.AdamW\n"
        "e = client.camera.position\n"
        "f = config.geometry.name\n"                     # a plugin section: its name selects the plugin
    )
    assert raw_reads(source) == []


def plugin_constructions(source: str) -> list[tuple[int, str]]:
    """(line, expression) of every plugin built by hand: ``get_plugin_class(…)(…)``, ``cls(cls.Config(…))``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Call) and getattr(func.func, "id", getattr(func.func, "attr", "")) == "get_plugin_class":
            found.append((node.lineno, ast.unparse(node)))
        elif isinstance(func, ast.Name) and func.id.islower() and node.args and isinstance(node.args[0], ast.Call):
            # a class looked up at run time (``cls``, ``plugin``); ``TorchRenderer(TorchRenderer.Config())`` names its class
            inner = node.args[0].func
            if isinstance(inner, ast.Attribute) and inner.attr == "Config" and ast.unparse(inner.value) == func.id:
                found.append((node.lineno, ast.unparse(node)))
    return sorted(set(found))


def test_plugins_are_built_through_the_config_package():
    offences = offences_outside_the_config_package(plugin_constructions)
    assert offences == [], ("build these with morph.config.create_plugin(config, SECTION) or "
                            "morph.config.default_plugin(SECTION, NAME):\n" + "\n".join(offences))


def test_the_check_finds_plugins_built_by_hand():
    source = (
        "a = get_plugin_class('renderer', 'torch')(config)\n"
        "cls = registry.get_plugin_class('geometry', name)\n"
        "b = cls(cls.Config())\n"
        "c = registry.get_plugin_class('metric', 'mvclip')(typed)\n"
        "d = create_plugin(config, 'renderer')\n"       # the way
        "e = default_plugin('geometry', 'body')\n"
        "f = cls.Config(**settings)\n"                  # a Config alone builds no plugin
        "g = FakeDiffusionPrior(FakeDiffusionPrior.Config())\n"  # a class by its own name, not a lookup
    )
    assert [line for line, _ in plugin_constructions(source)] == [1, 3, 4]
