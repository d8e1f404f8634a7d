"""``morph bench``: speed and memory measured in one run, written as JSON.

Each suite is a module with ``run(quick: bool = False) -> dict`` (JSON-serialisable numbers,
milliseconds unless a key says otherwise). Ratios are computed inside one run so that a shared
or throttled machine affects both sides alike.
"""

from __future__ import annotations

SUITES: dict[str, str] = {
    "startup": "morph.bench.startup",
    "prior": "morph.bench.prior",
    "render": "morph.bench.render",
    "sds": "morph.bench.sds",
    "run": "morph.bench.run",
    "export": "morph.export.bench",
}

__all__ = ["SUITES"]
