"""``morph bench``: speed and memory measured in one run, written as JSON.

* :mod:`.suites` — :class:`BenchSuite`, the core's :data:`CORE_SUITES`, :func:`available_suites`
  (plugins add theirs through the ``morph_bench_suites`` hook) and :func:`run_suites`, which runs
  each suite in isolation on one device with its wall time and peak CUDA memory;
* one module per core suite: :mod:`.startup`, :mod:`.prior`, :mod:`.render`, :mod:`.sds`,
  :mod:`.run` (one engine step by stage), :mod:`.checks`, :mod:`.export`, :mod:`.contention`;
* :mod:`.gpu_check` — the prepared GPU check; :mod:`.timing`, :mod:`.syncs`, :mod:`.models` —
  timing, host-sync counting and the full-size models the suites build.
"""

from __future__ import annotations

from ..lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {name: "morph.bench.suites" for name in (
    "BenchSuite", "CORE_SUITES", "DEVICES", "available_suites", "run_suites", "environment", "option")})
