"""The repository's test settings, for every test folder it holds (``tests/``, each plugin's
``tests/``, the example prior's): tests never reach the Hugging Face Hub, and torch runs on one
thread. They live here, at the root, because a plugin's tests must not depend on ``tests/``; a
plugin's tests pass without them too (copied out of the repository, say), only online and slower.

Fixtures come from morph's pytest plugin (:mod:`morph.testing.pytest_plugin`), which pytest loads
through morph's ``pytest11`` entry point; ``pytest_configure`` below registers it only when that
entry point did not (an install of morph older than it, or ``PYTEST_DISABLE_PLUGIN_AUTOLOAD``), so
it is never registered twice.
"""

from __future__ import annotations

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
# Tiny models on a 2-core machine: one intra-op thread avoids thread contention (measured ~4x
# faster); MORPH_TEST_THREADS raises it. Subprocesses inherit OMP_NUM_THREADS.
os.environ.setdefault("OMP_NUM_THREADS", os.environ.get("MORPH_TEST_THREADS", "1"))

import torch  # noqa: E402  (after the environment is set)

torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))

PLUGIN = "morph"  # the entry point's name; `-p no:morph` blocks both routes


def pytest_configure(config) -> None:
    import morph.testing.pytest_plugin as plugin

    manager = config.pluginmanager
    if manager.is_registered(plugin) or manager.has_plugin(PLUGIN) or manager.is_blocked(PLUGIN):
        return  # registered by the entry point (or by -p), or turned off
    manager.register(plugin, PLUGIN)  # pytest_configure is historic: the plugin's own still runs
