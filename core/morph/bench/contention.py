"""``morph bench contention``: how much a neighbouring busy process slows a run, before and after.

A tiny real run (the ``example`` capsule prior, the torch rasterizer and the tiny SD1.5 that a
plugin declares for benchmarks, hook ``morph_bench_models``; 64² renders, one view; plugins chosen
by name, so the core imports none) is timed in a fresh process per thread setup: its first steps alone, the rest
beside one busy single-threaded process (``while True: pass``, started by a ``morph_on_step``
hook), so both phases of a setup are measured back to back. The setups:

* ``before``: what morph did before ``morph.threads`` — torch's default thread count and
  libgomp's default wait policy (idle OpenMP threads spin);
* ``after``: morph's defaults — ``OMP_WAIT_POLICY=PASSIVE`` set before torch loads (as the
  CLI does) and ``run.threads=0`` (the CPUs this process may use);
* ``one_thread``: as ``after`` with ``run.threads=1`` (``--threads 1``), for comparison.

``OMP_NUM_THREADS`` & co. of the calling shell are removed for all, so that the defaults are
measured. The result per setup is the median step time alone and loaded and their ratio,
``slowdown`` (1.0 = a neighbour costs nothing); ``speedup_alone`` / ``speedup_loaded`` are
before's step time over after's. Other load on the machine changes between the setups' processes:
on a loaded machine "alone" is already contended (and before's spinning threads suffer most), so
read the ratios, and repeat on a quiet machine for the neighbour's own factor.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from ..hooks import hookimpl

#: removed from the children's environment: the defaults are what is measured
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS", "OMP_WAIT_POLICY", "KMP_BLOCKTIME",
               "GOMP_SPINCOUNT", "OPENBLAS_NUM_THREADS")
_WARMUP_STEPS = 3
_SETTLE_STEPS = 1  # the step during which the neighbour starts
SETUPS = ("before", "after", "one_thread")
_RUN = ["geometry.name=example", "renderer.name=torch", "diffusion.name=sd15", "run.device=cpu",
        "schedule.low_resolution=64", "schedule.high_resolution=64", "schedule.low_resolution_steps=0",
        "camera.num_views=1", "run.texture_resolution=16", "run.turntable_resolution=32", "run.preview_every=0",
        "run.checkpoint_every=0", "run.prompt='a lamp'", "sds.negative_prompt=''",
        # every step the same work: albedo over the background field (no textureless / random-colour steps)
        "shading.textureless_probability=0", "shading.random_background_probability=0"]


class _Neighbour:
    """A ``morph_on_step`` hook that starts the busy process after step ``start_after`` (alone before it)."""

    def __init__(self, start_after: int) -> None:
        self.start_after, self.process = start_after, None

    @hookimpl
    def morph_on_step(self, step: int, record: dict) -> None:
        if step == self.start_after and self.process is None:
            self.process = subprocess.Popen([sys.executable, "-c", "while True: pass"])

    def stop(self) -> None:
        if self.process is not None:
            self.process.kill()
            self.process.wait()


def _child(setup: str, models: str, output: str, steps: int) -> None:
    """In a fresh process: threads set up as ``setup`` says, ``steps`` steps alone, then as many beside a
    busy process; prints the step times of both phases."""
    if setup != "before":
        from morph.threads import prepare_environment

        prepare_environment()  # before torch loads, as the CLI does
    import torch

    threads = {"before": torch.get_num_threads(), "after": 0, "one_thread": 1}[setup]  # before: torch's default
    from morph.run import resolve_config
    from morph.hooks import get_plugin_manager
    from morph.run.engine import run

    alone_until = _WARMUP_STEPS + steps
    config = resolve_config(None, _RUN, values={"diffusion.model": models, "run.output": output,
                                               "optim.iterations": alone_until + _SETTLE_STEPS + steps,
                                               "run.threads": threads})
    neighbour = _Neighbour(start_after=alone_until - 1)
    get_plugin_manager().register(neighbour)
    try:
        folder = run(config, progress=False)
    finally:
        neighbour.stop()
    seconds = [json.loads(line)["seconds"] for line in (folder / "log.jsonl").read_text().splitlines()]
    print(json.dumps({"threads": torch.get_num_threads(), "alone": seconds[_WARMUP_STEPS:alone_until],
                      "loaded": seconds[alone_until + _SETTLE_STEPS:]}))


def _measure(setup: str, models: str, folder: Path, steps: int) -> dict:
    env = {key: value for key, value in os.environ.items() if key not in _THREAD_ENV}
    done = subprocess.run([sys.executable, "-m", "morph.bench.contention", setup, models, str(folder / setup),
                           str(steps)], capture_output=True, text=True, env=env, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"the {setup} run failed: {done.stderr.strip()[-1500:]}")
    report = json.loads(done.stdout.strip().splitlines()[-1])
    alone, loaded = (round(statistics.median(report[phase]) * 1e3, 2) for phase in ("alone", "loaded"))
    return {"threads": report["threads"], "alone_step_ms": alone, "loaded_step_ms": loaded,
            "slowdown": round(loaded / alone, 2)}


def _tiny_sd15(folder: Path) -> str:
    """The tiny SD1.5 a plugin declares for benchmarks (hook ``morph_bench_models``; morph-diffusion's)."""
    from .models import bench_model

    return bench_model(folder, "sd15")["diffusion.model"]


def run(quick: bool = False) -> dict:
    """Median step time alone / beside a busy process (steps timed per phase), for each of :data:`SETUPS`."""
    from ..threads import available_cpus

    steps = 6 if quick else 15
    results: dict = {"cpus": available_cpus(), "steps_timed": steps,
                     "load_average_1min": round(os.getloadavg()[0], 2)}
    with tempfile.TemporaryDirectory(prefix="morph-bench-contention-") as tmp:
        models = _tiny_sd15(Path(tmp) / "tiny")
        for setup in SETUPS:
            results[setup] = _measure(setup, models, Path(tmp), steps)
    for condition in ("alone", "loaded"):
        results[f"speedup_{condition}"] = round(results["before"][f"{condition}_step_ms"]
                                                / results["after"][f"{condition}_step_ms"], 2)
    return results


if __name__ == "__main__":
    _child(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]))
