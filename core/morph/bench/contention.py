"""``morph bench contention``: how much a neighbouring busy process slows a run, before and after.

A tiny real run (the ``example`` capsule prior, the torch rasterizer and the tiny SD1.5 that
``morph dev tiny-models`` writes, 64² renders, one view; plugins chosen by name, so the core
imports none) is timed in fresh processes, alone and beside one busy single-threaded process
(``while True: pass``), under these thread setups:

* ``before``: what morph did before ``morph.threads`` — torch's default thread count and
  libgomp's default wait policy (idle OpenMP threads spin);
* ``after``: morph's defaults — ``OMP_WAIT_POLICY=PASSIVE`` set before torch loads (as the
  CLI does) and ``run.threads=0`` (the CPUs this process may use);
* ``one_thread``: as ``after`` with ``run.threads=1`` (``--threads 1``), for comparison.

``OMP_NUM_THREADS`` & co. of the calling shell are removed for both, so that the defaults are
measured. The result per setup is the median step time alone and loaded and their ratio,
``slowdown`` (1.0 = a neighbour costs nothing); ``speedup_alone`` / ``speedup_loaded`` are
before's step time over after's. The four processes run one after another, so other load on
the machine affects them only roughly alike: on a loaded machine "alone" is already contended
(and before's spinning threads suffer most), so compare the speedups there; repeat on a quiet
machine for the neighbour's own factor.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: removed from the children's environment: the defaults are what is measured
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS", "OMP_WAIT_POLICY", "KMP_BLOCKTIME",
               "GOMP_SPINCOUNT", "OPENBLAS_NUM_THREADS")
_WARMUP_STEPS = 3
SETUPS = ("before", "after", "one_thread")
_RUN = ["geometry.name=example", "renderer.name=torch", "diffusion.name=sd15", "run.device=cpu",
        "schedule.low_resolution=64", "schedule.high_resolution=64", "schedule.low_resolution_steps=0",
        "camera.num_views=1", "run.texture_resolution=16", "run.turntable_resolution=32", "run.preview_every=0",
        "run.checkpoint_every=0", "run.prompt='a lamp'", "sds.negative_prompt=''"]


def _child(setup: str, models: str, output: str, steps: int) -> None:
    """In a fresh process: set threads up as ``setup`` says, run ``steps`` steps, print the step times."""
    if setup != "before":
        from morph.threads import prepare_environment

        prepare_environment()  # before torch loads, as the CLI does
    import torch

    threads = {"before": torch.get_num_threads(), "after": 0, "one_thread": 1}[setup]  # before: torch's default
    from morph.config import resolve_config
    from morph.run.engine import run

    config = resolve_config(None, [*_RUN, f"diffusion.model={models}", f"run.output={output}",
                                   f"optim.iterations={steps}", f"run.threads={threads}"])
    folder = run(config, progress=False)
    seconds = [json.loads(line)["seconds"] for line in (folder / "log.jsonl").read_text().splitlines()]
    print(json.dumps({"threads": torch.get_num_threads(), "seconds": seconds}))


def _measure(setup: str, models: str, folder: Path, steps: int, loaded: bool) -> dict:
    env = {key: value for key, value in os.environ.items() if key not in _THREAD_ENV}
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if loaded else None
    try:
        if busy is not None:
            time.sleep(0.5)  # let it take its core
        out = folder / f"{setup}-{'loaded' if loaded else 'alone'}"
        done = subprocess.run([sys.executable, "-m", "morph.bench.contention", setup, str(models), str(out),
                               str(steps)], capture_output=True, text=True, env=env, timeout=1800)
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
    if done.returncode != 0:
        raise RuntimeError(f"the {setup} run failed: {done.stderr.strip()[-1500:]}")
    report = json.loads(done.stdout.strip().splitlines()[-1])
    timed = report["seconds"][_WARMUP_STEPS:] or report["seconds"]
    return {"threads": report["threads"], "step_ms": round(statistics.median(timed) * 1e3, 2)}


def _tiny_sd15(folder: Path) -> str:
    """The tiny SD1.5 folder written by ``morph dev tiny-models`` (a command of morph-diffusion)."""
    done = subprocess.run([sys.executable, "-m", "morph_cli", "dev", "tiny-models", str(folder), "--json"],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"`morph dev tiny-models` failed (is morph-diffusion installed?): "
                           f"{done.stderr.strip()[-500:]}")
    return json.loads(done.stdout)["sd15"]["model"]


def run(quick: bool = False) -> dict:
    """Median step time alone / beside a busy process, for the ``before`` and ``after`` setups."""
    from ..threads import available_cpus

    steps = _WARMUP_STEPS + (3 if quick else 10)
    results: dict = {"cpus": available_cpus(), "steps_timed": steps - _WARMUP_STEPS,
                     "load_average_1min": round(os.getloadavg()[0], 2)}
    with tempfile.TemporaryDirectory(prefix="morph-bench-contention-") as tmp:
        models = _tiny_sd15(Path(tmp) / "tiny")
        for setup in SETUPS:
            alone = _measure(setup, models, Path(tmp), steps, loaded=False)
            loaded = _measure(setup, models, Path(tmp), steps, loaded=True)
            results[setup] = {"threads": alone["threads"], "alone_step_ms": alone["step_ms"],
                              "loaded_step_ms": loaded["step_ms"],
                              "slowdown": round(loaded["step_ms"] / alone["step_ms"], 2)}
    for condition in ("alone", "loaded"):
        results[f"speedup_{condition}"] = round(results["before"][f"{condition}_step_ms"]
                                                / results["after"][f"{condition}_step_ms"], 2)
    return results


if __name__ == "__main__":
    _child(sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]))
