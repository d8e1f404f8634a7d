"""``morph bench run``: one engine step split into stages, at 64² and 256², on one device.

A real step of the engine (:func:`morph.run.step.optimisation_step`) with 4 views, timed from
outside by :mod:`morph.bench.stages`: the ``body`` prior (default build; ``--option
geometry=NAME`` picks another geometry plugin; the TinyPrior when it cannot load, and the JSON
says so), the torch rasterizer, the thesis' albedo field and background, and the core's
weight-free ``FakeDiffusionPrior`` in place of the diffusion model (the diffusion model's own
cost is the ``diffusion`` and ``recipe`` suites of morph-diffusion). Every step is the costly
kind: albedo·shading over the background field (a real run renders some steps textureless or
over a random colour, which skip the fields). Per resolution:

* ``step_ms``: the plain step (no stage synchronisation: what a run pays), median;
* ``stages_ms``: the median of each stage (see :mod:`morph.bench.stages`), with CUDA
  synchronisation at stage boundaries;
* ``all_but_diffusion_ms``: ``step − objective − objective_backward``;
* ``syncs_per_step``: host synchronisation points of one step (:mod:`morph.bench.syncs`): the
  total, those outside the rasterizer and CPU-only code (the step's own: at most 1), by place,
  and ``on_an_accelerator``: those that would wait for a GPU (all but ``syncs.cpu_only()``), by function.

Target: everything but the diffusion model at most 100 ms per step at 256² on a 2-thread CPU.
"""

from __future__ import annotations

import contextlib
import statistics
import time
from typing import Iterator

TARGET_ALL_BUT_DIFFUSION_MS = 100.0
RESOLUTIONS = (64, 256)


@contextlib.contextmanager
def bench_plugins() -> Iterator[None]:
    """The core's weight-free test plugins (``fake`` diffusion, ``tiny`` geometry) registered for the
    duration, and the registry as it was afterwards (a bench must not leave plugins behind)."""
    from .. import registry
    from ..testing.fakes import FakeDiffusionPrior
    from ..testing.tiny_prior import TinyPrior

    saved = dict(registry._registered)
    registry.register_plugin("diffusion", FakeDiffusionPrior)
    registry.register_plugin("geometry", TinyPrior)
    try:
        yield
    finally:
        for key in [key for key in registry._registered if key not in saved]:
            registry.unregister_plugin(*key)
        for (kind, name), cls in saved.items():
            registry.register_plugin(kind, cls, name)


def geometry_session_overrides(name: str) -> tuple[list[str], str]:
    """Config overrides selecting geometry plugin ``name`` and a label; the core's TinyPrior when it
    cannot load (call inside :func:`bench_plugins`)."""
    from ..config import default_plugin
    from ..errors import MorphError

    if name == "tiny":
        return ["geometry.name=tiny"], "tiny (morph.testing.TinyPrior)"
    try:
        default_plugin("geometry", name)  # builds or loads the default prior now, not inside a timing
        return [f"geometry.name={name}"], f"{name} (default config)"
    except (MorphError, ImportError, OSError) as exc:  # plugins are optional: fall back and say so
        return ["geometry.name=tiny"], f"tiny ({name} unavailable: {type(exc).__name__}: {str(exc)[:200]})"


def build_bench_session(overrides: list[str], device: str, plugin_factory=None):
    """A run session for benchmarking: 4 views, every step textured over the background field."""
    from ..run import resolve_config
    from ..run.session import build_session

    config = resolve_config(overrides=[
        "run.prompt=a person", f"run.device={device}", "shading.textureless_probability=0",
        "shading.random_background_probability=0", *overrides])
    return build_session(config, plugin_factory)


def measure_session(session, steps: list[int], warmup: int = 1, deterministic: bool | None = None,
                    plain: bool = True) -> dict:
    """Time ``session`` at step indices ``steps`` (the schedule decides each step's resolution).

    ``deterministic``: torch's deterministic kernels on or off (None: as a run on that device).
    ``plain=False`` skips the plain steps (``step_ms`` is then the timed steps' total: slow models).

    Returns {"step_ms", "stages_ms", "all_but_diffusion_ms", "skipped_steps", "syncs_per_step"}:
    plain steps first (their median), then the same indices through the timed proxies.
    """
    from ..kernels import torch_formulations
    from ..run.randomness import deterministic_algorithms, wants_determinism
    from ..run.step import optimisation_step
    from .stages import Stopwatch, timed_step
    from .syncs import HOST_SIDE, RENDER_LAYER, count_syncs, cpu_kernel_files, device_syncs

    if deterministic is None:
        deterministic = wants_determinism("auto", session.device)
    plain_ms, timed_ms, stages, skipped = [], [], {}, 0
    with deterministic_algorithms(deterministic):
        for step in steps[:1] * warmup:
            optimisation_step(session, step)
        for step in steps:  # plain and timed steps alternate, so that a varying load hits both alike
            if plain:
                began = time.perf_counter()
                skipped += optimisation_step(session, step).skipped  # ends with the step's one host sync
                plain_ms.append((time.perf_counter() - began) * 1e3)
            outcome, totals, seconds = timed_step(session, step, Stopwatch())
            timed_ms.append(seconds * 1e3)
            skipped += outcome.skipped
            for name, seconds in totals.items():
                stages.setdefault(name, []).append(seconds * 1e3)
        # counted through the torch formulations, the code a GPU step runs (the CPU kernels read
        # their inputs on the host by design); counting slows the step: not timed
        with torch_formulations(), count_syncs() as syncs:
            if plain:
                optimisation_step(session, steps[0])
    own = syncs.outside(*HOST_SIDE, *RENDER_LAYER, *cpu_kernel_files())
    result = {"step_ms": round(statistics.median(plain_ms or timed_ms), 2),
              "timed_step_ms": round(statistics.median(timed_ms), 2),
              "stages_ms": {name: round(statistics.median(values), 2) for name, values in stages.items()},
              "skipped_steps": skipped}
    if plain:
        result["syncs_per_step"] = {"total": syncs.total, "outside_render_layer_and_cpu_only_code": len(own),
                                    "by_place": syncs.summary(), "on_an_accelerator": device_syncs(syncs)}
    diffusion = result["stages_ms"].get("objective", 0.0) + result["stages_ms"].get("objective_backward", 0.0)
    result["all_but_diffusion_ms"] = round(result["step_ms"] - diffusion, 2)
    return result


def run(quick: bool = False, device: str = "cpu", options: dict | None = None) -> dict:
    with bench_plugins():
        return _run(quick, device, options or {})


def _run(quick: bool, device: str, options: dict) -> dict:
    import torch

    from .suites import option

    repeats = option(options, "repeats", 3 if quick else 10)
    overrides, prior_label = geometry_session_overrides(option(options, "geometry", "body"))
    overrides += ["diffusion.name=fake", "diffusion.num_views=4", "schedule.low_resolution_steps=0"]
    results: dict = {"prior": prior_label, "diffusion": "fake (weight-free stand-in for the diffusion model)",
                     "views": 4, "device": device, "threads": torch.get_num_threads(), "repeats": repeats}
    for resolution in RESOLUTIONS:
        session = build_bench_session([*overrides, f"schedule.high_resolution={resolution}"], device)
        results[f"{resolution}px"] = measure_session(session, list(range(repeats)))
    if device == "cpu":  # determinism is on by default on the CPU: its cost, measured in the same run
        loose = build_bench_session([*overrides, f"schedule.high_resolution={RESOLUTIONS[-1]}"], device)
        results[f"{RESOLUTIONS[-1]}px_nondeterministic"] = measure_session(loose, list(range(repeats)),
                                                                           deterministic=False)
        results["deterministic_cost_ratio"] = round(
            results[f"{RESOLUTIONS[-1]}px"]["step_ms"] / results[f"{RESOLUTIONS[-1]}px_nondeterministic"]["step_ms"], 3)
    high = results[f"{RESOLUTIONS[-1]}px"]
    results["target_all_but_diffusion_ms"] = TARGET_ALL_BUT_DIFFUSION_MS
    results["within_target"] = high["all_but_diffusion_ms"] <= TARGET_ALL_BUT_DIFFUSION_MS
    return results
