"""``morph bench prior``: geometric priors — vertices forward+backward, cold build, warm load.

For each geometry plugin (default ``body`` and ``ictface``; ``$MORPH_BENCH_GEOMETRIES`` takes a
comma-separated list), with its default config:

* ``cold``: a fresh process constructs the prior with an empty temporary ``MORPH_CACHE_DIR``, so
  the prior is built from its source (the body prior samples its shapes through anny);
  ``construct_cpu_s`` is its CPU time, which a shared machine inflates less than wall time. Third-
  party caches stay where they are — anny's own (``ANNY_CACHE_DIR``), whose first fill (about a
  minute and ~0.9 GB of MakeHuman data, once per installation) is not part of our build and is
  not measured here. For a plugin with a sampler, ``sample_2_shapes_s`` is the sampler's fixed
  cost (for body: loading anny from its cache).
* ``warm``: a second fresh process constructs it again from that cache; ``imports_anny`` tells
  whether the cached load touched anny (it must not).
* ``fwd_bwd``: in this process, box activation -> ``vertices`` -> weighted sum -> backward for
  batch 1 and 4 (target: under 2 ms at batch 1 for K = 100 on a CPU), with torch's thread
  count and again with one thread (``fwd_bwd_1_thread``).

A plugin that fails to construct (e.g. ictface without its data) is reported with its error.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

from .timing import measure_ms

DEFAULT_GEOMETRIES = ("body", "ictface")
TARGET_FWD_BWD_MS = 2.0
_LOAD = """
import json, resource, sys, time
start = time.perf_counter()
import torch
from morph.config import default_plugin
imported = time.perf_counter()
cpu = resource.getrusage(resource.RUSAGE_SELF)
prior = default_plugin("geometry", {name!r})
done = time.perf_counter()
used = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({{"import_s": round(imported - start, 3), "construct_s": round(done - imported, 3),
                  "construct_cpu_s": round(used.ru_utime + used.ru_stime - cpu.ru_utime - cpu.ru_stime, 3),
                  "imports_anny": "anny" in sys.modules}}))
"""
_SAMPLE = """
import json, time
from morph.registry import get_plugin_class
cls = get_plugin_class("geometry", {name!r})
start = time.perf_counter()
cls.sample_shapes(2, 0)
print(json.dumps({{"sample_2_shapes_s": round(time.perf_counter() - start, 3)}}))
"""


def _subprocess_json(code: str, cache: str) -> dict:
    env = {**os.environ, "MORPH_CACHE_DIR": cache}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=1800)
    if result.returncode != 0:
        lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
        return {"error": lines[-1] if lines else f"exit code {result.returncode}"}
    return json.loads(result.stdout.strip().splitlines()[-1])


def _fwd_bwd(prior, batch: int, repeats: int) -> dict:
    import torch

    from ..prior.box import box_activation, z_init

    lower, upper = prior.bounds
    z = z_init(lower, upper).repeat(batch, 1).requires_grad_(True)
    weights = torch.randn(batch, prior.topology.num_vertices, 3, generator=torch.Generator().manual_seed(0))

    def step() -> None:
        loss = (prior.vertices(box_activation(z, lower, upper)) * weights).sum()
        loss.backward()
        z.grad = None

    return measure_ms(step, repeats=repeats, warmup=5)


def _bench_geometry(name: str, quick: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="morph-bench-prior-") as cache:
        cold = _subprocess_json(_LOAD.format(name=name), cache)
        if "error" in cold:
            return {"status": "skipped", "error": cold["error"]}
        cold.pop("imports_anny")
        warm = _subprocess_json(_LOAD.format(name=name), cache)
        from ..config import default_plugin
        from ..registry import get_plugin_class

        cls = get_plugin_class("geometry", name)
        if hasattr(cls, "sample_shapes"):  # the fixed cost of a sampler (anny's load for body)
            cold.update(_subprocess_json(_SAMPLE.format(name=name), cache))
        previous = os.environ.get("MORPH_CACHE_DIR")
        os.environ["MORPH_CACHE_DIR"] = cache
        try:
            prior = default_plugin("geometry", name)
        finally:
            if previous is None:
                os.environ.pop("MORPH_CACHE_DIR")
            else:
                os.environ["MORPH_CACHE_DIR"] = previous
    import torch

    repeats = 20 if quick else 200
    timings = {f"batch_{batch}": _fwd_bwd(prior, batch, repeats) for batch in (1, 4)}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # on a shared CPU, one thread often beats several contended ones
    try:
        single = {f"batch_{batch}": _fwd_bwd(prior, batch, repeats) for batch in (1, 4)}
    finally:
        torch.set_num_threads(threads)
    batch_1 = min(timings["batch_1"]["median_ms"], single["batch_1"]["median_ms"])
    return {"status": "ok", "num_coefficients": prior.num_coefficients,
            "num_vertices": prior.topology.num_vertices, "cold": cold, "warm": warm,
            "fwd_bwd": timings, "fwd_bwd_1_thread": single, "target_fwd_bwd_ms": TARGET_FWD_BWD_MS,
            "fwd_bwd_within_target": batch_1 < TARGET_FWD_BWD_MS}


def run(quick: bool = False, geometries: list[str] | None = None) -> dict:
    if geometries is None:
        chosen = os.environ.get("MORPH_BENCH_GEOMETRIES", "")
        geometries = [g.strip() for g in chosen.split(",") if g.strip()] or list(DEFAULT_GEOMETRIES)
    import torch

    results = {"torch_threads": torch.get_num_threads()}
    for name in geometries:
        results[name] = _bench_geometry(name, quick)
    return results
