"""The suites of ``morph bench`` and the runner that measures them in one run, written as JSON.

A suite is a :class:`BenchSuite`: a name and ``run(device, options) -> dict`` (JSON-serialisable
numbers, milliseconds unless a key says otherwise). The core's suites are listed in
:data:`CORE_SUITES`; plugins add theirs through the ``morph_bench_suites`` hook (morph-diffusion
adds ``diffusion`` and ``recipe``, the full-size random-initialised MVDream), so the core never
imports a plugin: suites create plugins by name through :mod:`morph.registry`.

:func:`run_suites` runs the chosen suites on one device: each in isolation (an exception is
recorded as the suite's ``error``, the others still run), with its wall time and, on CUDA, its
peak ``torch.cuda.max_memory_allocated`` (reset before each suite). A suite whose ``requires``
names a module that is not installed is recorded as ``{"skipped": "needs DIST (module M is not
installed): pip install DIST"}`` instead of failing (a lean install, e.g. the GPU-check kit,
may leave a large package out). Ratios are computed inside one run so that a shared or
throttled machine affects both sides alike.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from typing import Callable

__all__ = ["BenchSuite", "CORE_SUITES", "DEVICES", "available_suites", "run_suites", "environment", "option"]

DEVICES = ("cpu", "cuda")


@dataclass(frozen=True)
class BenchSuite:
    """One benchmark suite.

    Attributes:
        name: the suite's name on the command line (``morph bench NAME``).
        run: ``run(device, options) -> dict``; ``device`` is "cpu" or "cuda", ``options`` the
            ``--option KEY=VALUE`` pairs (strings) plus ``quick`` (bool).
        devices: the devices it measures; on another device ``morph bench`` skips it unless
            it is named explicitly.
        description: one line for ``morph bench --list``.
        requires: (module, distribution) pairs the suite imports; when one is missing the suite
            is skipped with that reason.
    """

    name: str
    run: Callable[[str, dict], dict]
    devices: tuple[str, ...] = DEVICES
    description: str = ""
    requires: tuple[tuple[str, str], ...] = ()

    def missing(self) -> str | None:
        """Why the suite cannot run here (a required module is not installed), or None."""
        import importlib.util

        for module, distribution in self.requires:
            try:
                found = importlib.util.find_spec(module) is not None
            except (ImportError, ValueError):
                found = False
            if not found:
                return f"needs {distribution} (module {module} is not installed): pip install {distribution}"
        return None


def option(options: dict, key: str, default):
    """``options[key]`` converted to the type of ``default`` (bools accept 1/0/true/false/yes/no)."""
    value = options.get(key, default)
    if isinstance(default, bool) and isinstance(value, str):
        return value.strip().lower() in ("1", "true", "yes", "on")
    return type(default)(value) if default is not None and not isinstance(value, type(default)) else value


def _module_suite(name: str, module: str, devices: tuple[str, ...], description: str,
                  requires: tuple[tuple[str, str], ...] = ()) -> BenchSuite:
    """A suite from a module's ``run(quick)`` (CPU-only suites) or ``run(quick, device, options)``."""
    def run(device: str, options: dict) -> dict:
        target = importlib.import_module(module)
        if devices == ("cpu",):
            return target.run(quick=bool(options.get("quick")))
        return target.run(quick=bool(options.get("quick")), device=device, options=options)
    return BenchSuite(name, run, devices, description, requires)


CORE_SUITES: tuple[BenchSuite, ...] = (
    _module_suite("startup", "morph.bench.startup", ("cpu",), "CLI start-up: morph --help, list-plugins"),
    _module_suite("prior", "morph.bench.prior", ("cpu",), "geometric priors: cold build, warm load, fwd+bwd"),
    _module_suite("render", "morph.bench.render", DEVICES, "rasterizers, differentiable frame, albedo field"),
    _module_suite("sds", "morph.bench.sds", DEVICES, "one score-distillation step on the fake prior"),
    _module_suite("run", "morph.bench.run", DEVICES, "one engine step split into stages, 64² and 256²"),
    _module_suite("dressing", "morph.bench.dressing", DEVICES,
                  "bare vs dressed prior: vertices and render fwd+bwd per step, memory the layers add"),
    _module_suite("checks", "morph.bench.checks", DEVICES,
                  "CUDA vs CPU rasterizer, moderngl's GL_RENDERER, field kernel vs torch ops"),
    _module_suite("export", "morph.bench.export", ("cpu",), "OBJ / GLB / validator on a body-sized mesh",
                  (("trimesh", "trimesh"), ("pygltflib", "pygltflib"))),
    _module_suite("contention", "morph.bench.contention", ("cpu",),
                  "a tiny run alone and beside a busy process, torch's thread defaults vs morph's"),
)


def available_suites() -> dict[str, BenchSuite]:
    """The core's suites and every plugin's (``morph_bench_suites`` hook), by name."""
    from ..errors import PluginError
    from ..hooks import get_plugin_manager

    suites = {suite.name: suite for suite in CORE_SUITES}
    for contributed in get_plugin_manager().hook.morph_bench_suites():
        for suite in contributed or ():
            if suite.name in suites:
                raise PluginError(f"two benchmark suites are named {suite.name!r}; rename the plugin's suite")
            suites[suite.name] = suite
    return suites


def environment(device: str) -> dict:
    """Where the numbers come from: one ``summary`` line (GPU, torch, CUDA) and its parts."""
    import os
    import platform

    import torch

    from .. import allocator

    info = {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(), "torch": torch.__version__, "cuda": torch.version.cuda,
            "torch_threads": torch.get_num_threads(), "cpu_count": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2), "device": device,
            "keeps_freed_memory": allocator.keeps_freed_memory()}
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name()
        info["gpu_memory_GiB"] = round(torch.cuda.get_device_properties(0).total_memory / 2**30, 1)
        info["cudnn"] = torch.backends.cudnn.version()
    gpu = info.get("gpu", "no CUDA device")
    info["summary"] = (f"{gpu} · torch {torch.__version__} · CUDA {torch.version.cuda or 'none'} · "
                       f"{info['cpu_count']} CPUs ({info['torch_threads']} torch threads, "
                       f"load {info['load_average_1min']})")
    return info


def run_suites(names: list[str] | None, device: str = "cpu", options: dict | None = None,
               progress: Callable[[str], None] = lambda name: None) -> dict:
    """Run suites ``names`` (default: every suite for ``device``) and return the JSON document.

    An unknown name raises ``ConfigError``; a suite that fails is recorded as
    ``{"error": "Type: message"}`` and the others still run.
    """
    from ..errors import ConfigError

    if device not in DEVICES:
        raise ConfigError(f"bench device must be one of {', '.join(DEVICES)}; got {device!r}")
    suites = available_suites()
    unknown = [name for name in names or () if name not in suites]
    if unknown:
        raise ConfigError(f"unknown benchmark suite(s) {unknown}; available: {', '.join(suites)}")
    import torch

    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("morph bench --device cuda: torch sees no CUDA device "
                          f"(torch {torch.__version__}, built for CUDA {torch.version.cuda or 'none'}); "
                          "install a CUDA build of torch or use --device cpu")
    chosen = list(names) if names else [name for name, suite in suites.items() if device in suite.devices]
    from ..allocator import keep_freed_memory

    keep_freed_memory()  # as a run does (morph.allocator): every suite measures the same allocator
    document: dict = {"environment": environment(device), "options": dict(options or {}),
                      "skipped_suites": {name: "not asked for" if names else f"measures {', '.join(suite.devices)} only"
                                         for name, suite in suites.items() if name not in chosen}}
    for name in chosen:
        progress(name)
        reason = suites[name].missing()
        document[name] = {"skipped": reason} if reason else _run_one(suites[name], device, dict(options or {}))
    return document


def _run_one(suite: BenchSuite, device: str, options: dict) -> dict:
    import torch

    cuda = device == "cuda"
    if cuda:
        torch.cuda.synchronize()
        torch.cuda.empty_cache()
        torch.cuda.reset_peak_memory_stats()
    began = time.perf_counter()
    try:
        result = suite.run(device, options)
    except Exception as exc:  # one broken suite must not lose the others' numbers
        result = {"error": f"{type(exc).__name__}: {exc}"[:2000]}
    if not isinstance(result, dict):
        result = {"result": result}
    result["suite_wall_s"] = round(time.perf_counter() - began, 2)
    if cuda:
        result["peak_memory_allocated_GiB"] = round(torch.cuda.max_memory_allocated() / 2**30, 3)
    return result
