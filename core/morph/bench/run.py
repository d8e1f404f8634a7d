"""``morph bench run``: one optimisation step split into stages, at 64² and 256², on this machine.

A real step of the engine (``morph.run.step.optimisation_step``, deterministic kernels as on a
CPU run) with 4 views: the body prior (the default build when it is cached, else a quick build
from 16 shapes — same 13,718-vertex topology; the TinyPrior when the body plugin cannot load),
the torch rasterizer, the thesis' albedo field and background, and the tiny SD1.5 of
``morph dev tiny-models`` as the diffusion model. Every step is the costly kind: albedo·shading
over the background field (a real run renders half its steps textureless and half over a
random colour, which skip the fields). Stages (median ms over the repeats):
``prior``, ``render``, ``field``, ``objective`` (resize + VAE + UNet), ``objective_backward``
(VAE encoder backward), ``backward`` (renders to z and fields), ``optimizer``.

Target: everything but the diffusion model — ``step − objective − objective_backward`` —
at most 150 ms per step at 256² on the CPU.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

TARGET_ALL_BUT_DIFFUSION_MS = 150.0
RESOLUTIONS = (64, 256)
_SMALL_BODY = ["geometry.num_shapes=16", "geometry.num_components=8"]


def _geometry_overrides() -> tuple[list[str], str]:
    """Overrides selecting the body prior (default build if cached) or the TinyPrior, and a label."""
    try:
        from morph_body.prior import BodyConfig, cached_prior_path

        if cached_prior_path(BodyConfig()).is_file():
            return ["geometry.name=body"], "body (default build)"
        return ["geometry.name=body", *_SMALL_BODY], "body (quick build: 16 shapes, K=8)"
    except Exception as exc:  # the body plugin is optional: fall back and say so
        from morph.registry import register_plugin
        from morph.testing.tiny_prior import TinyPrior

        register_plugin("geometry", TinyPrior)
        return ["geometry.name=tiny"], f"tiny (body unavailable: {type(exc).__name__}: {exc})"


def _session(resolution: int, overrides: list[str], models: Path, deterministic: bool):
    from morph.config import resolve_config
    from morph.run.session import build_session

    config = resolve_config(overrides=[*overrides, "diffusion.name=sd15", f"diffusion.model={models / 'sd15'}",
                                       "run.prompt=a person", "run.device=cpu", "schedule.low_resolution_steps=0",
                                       "shading.textureless_probability=0", "shading.random_background_probability=0",
                                       f"schedule.high_resolution={resolution}",
                                       f"run.deterministic={'on' if deterministic else 'off'}"])
    return build_session(config)


def _measure(session, repeats: int, warmup: int, deterministic: bool) -> dict:
    from morph.run.randomness import deterministic_algorithms
    from morph.run.step import Stopwatch, optimisation_step

    samples: dict[str, list[float]] = {}
    with deterministic_algorithms(deterministic):
        for index in range(warmup + repeats):
            stopwatch = Stopwatch()
            began = time.perf_counter()
            optimisation_step(session, index, stopwatch)
            total = time.perf_counter() - began
            if index < warmup:
                continue
            for name, seconds in {**stopwatch.totals, "step": total}.items():
                samples.setdefault(name, []).append(seconds * 1e3)
    result = {f"{name}_ms": round(statistics.median(values), 2) for name, values in samples.items()}
    diffusion = result.get("objective_ms", 0.0) + result.get("objective_backward_ms", 0.0)
    result["all_but_diffusion_ms"] = round(result["step_ms"] - diffusion, 2)
    return result


def run(quick: bool = False) -> dict:
    import torch

    from morph_diffusion.tiny import write_tiny_models

    repeats, warmup = (3, 1) if quick else (10, 2)
    overrides, prior_label = _geometry_overrides()
    results: dict = {"prior": prior_label, "diffusion": "sd15 (tiny random weights, 64 px)", "views": 4,
                     "threads": torch.get_num_threads(), "repeats": repeats}
    with tempfile.TemporaryDirectory(prefix="morph-bench-run-") as folder:
        models = write_tiny_models(Path(folder) / "tiny").root
        for resolution in RESOLUTIONS:
            session = _session(resolution, overrides, models, deterministic=True)
            results[f"{resolution}px"] = _measure(session, repeats, warmup, deterministic=True)
        loose = _session(RESOLUTIONS[-1], overrides, models, deterministic=False)
        results[f"{RESOLUTIONS[-1]}px_nondeterministic"] = _measure(loose, repeats, warmup, deterministic=False)
    high = results[f"{RESOLUTIONS[-1]}px"]
    results["target_all_but_diffusion_ms"] = TARGET_ALL_BUT_DIFFUSION_MS
    results["within_target"] = high["all_but_diffusion_ms"] <= TARGET_ALL_BUT_DIFFUSION_MS
    results["deterministic_cost_ratio"] = round(
        high["step_ms"] / results[f"{RESOLUTIONS[-1]}px_nondeterministic"]["step_ms"], 3)
    return results
