"""``python -m morph.bench.gpu_check``: the whole GPU check in one time-boxed command, one JSON.

What ``tools/gpu-check.sh run`` calls on the GPU machine once the kit is installed. Tasks, in
order of what matters most when time runs short:

* every ``morph bench`` suite for the device (``recipe`` first: the full-size random-initialised
  MVDream recipe at 64² and 256², its projected 7000-step time and peak memory; then ``checks``:
  rasterizer CUDA vs CPU, moderngl's ``GL_RENDERER``, hash-grid kernels vs torch ops; then
  ``vae_precision``, ``run``, ``diffusion``, ``render``, ``sds`` and any plugin's suite);
* ``run_check``: a 50-step ``morph run`` with the tiny MVDream a plugin declares (hook
  ``morph_bench_models``) on the body prior, whose outputs then go through the validators the CPU tests use (the OBJ's
  polygons, the GLB's primitives and joints, the Khronos glTF validator where Node.js is
  installed, ``pxr.UsdValidation`` on ``mesh.usdc``); a validator that cannot run here is
  recorded with its reason.

The tasks run in a worker process that reports each start and result as one JSON line; this
process watches it. Each task has a share of ``--budget-s`` (a task that finishes early leaves
its time to the next); a task past its deadline is killed, recorded as ``timed_out``, and a new
worker goes on with the rest. After every task the document is rewritten atomically to
``--out``, so a check cut off from outside still leaves every finished result. The document's
``headline`` gathers the numbers to report: projected 7000-step minutes and peak GPU memory
against the targets (5 min, 16 GiB on one H100), per-stage times at 256², syncs per step, the
agreement checks and the run's validators.

``--tiny`` runs the same code path with the tiny models and sizes (the CPU dry run the tests
use: ``--device cpu --tiny``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["TASK_SHARES", "main", "headline", "run_tasks"]

#: the tasks' shares of --budget-s (seconds of a 330 s budget), most important first; first
#: compiles (numba's CPU kernels for the CPU references, Triton's) fall into the first task using them
TASK_SHARES = {"recipe": 90, "checks": 50, "vae_precision": 25, "run_check": 60, "run": 40, "diffusion": 40,
               "render": 15, "sds": 10}
OTHER_SUITE_SHARE = 15
DEFAULT_BUDGET_S = 300.0
RUN_STEPS = 50
TARGET_MINUTES, TARGET_PEAK_GIB = 5.0, 16.0
TINY_OPTIONS = {"quick": True, "geometry": "tiny", "mvdream": "tiny", "recipe_on_cpu": "true", "repeats": "1",
                "size": "16"}
_POLL_S = 0.25


# -- the worker (one process, the tasks in order, one JSON line per event) ----------------------------

def _emit(events: Path, record: dict) -> None:
    with events.open("a") as handle:
        handle.write(json.dumps(record, default=str) + "\n")


def _worker(args) -> int:
    from .suites import available_suites, environment

    events = Path(args.events)
    _emit(events, {"event": "environment", "environment": environment(args.device)})
    suites = available_suites()
    options = dict(TINY_OPTIONS) if args.tiny else {}
    for task in args.tasks.split(","):
        _emit(events, {"event": "start", "task": task, "time": time.time()})
        began = time.perf_counter()
        try:
            if task == "run_check":
                result = _run_check(args)
            else:
                from .suites import run_suites

                result = run_suites([task], args.device, options)[task] if task in suites else \
                    {"skipped": f"no suite {task!r} here"}
        except Exception as exc:  # recorded; the other tasks still run
            result = {"error": f"{type(exc).__name__}: {exc}"[:2000]}
        result.setdefault("task_wall_s", round(time.perf_counter() - began, 2))
        _emit(events, {"event": "done", "task": task, "result": result})
    return 0


def _morph(*arguments: str, timeout: float | None = None) -> subprocess.CompletedProcess:
    """The ``morph`` command of this Python (as a user runs it), output captured."""
    return subprocess.run([sys.executable, "-m", "morph_cli", *arguments], capture_output=True, text=True,
                          timeout=timeout, check=False)


def _run_check(args) -> dict:
    """A ``morph run`` of ``RUN_STEPS`` steps with the tiny MVDream, then the output validators."""
    from .models import bench_model

    work = Path(args.work)
    models = work / "tiny-models"
    try:  # the tiny MVDream a plugin declares for benchmarks (hook morph_bench_models)
        tiny = bench_model(models, "mvdream")
    except Exception as exc:  # noqa: BLE001 - recorded; the validators need the run
        return {"error": f"the tiny models could not be written: {type(exc).__name__}: {exc}"[:1000]}
    folder = work / "run"
    steps = 2 if args.tiny else RUN_STEPS
    command = ["run", "--geom", "body", "--diffusion", "mvdream", "-p", "a tall basketball player", "-o", str(folder),
               "--overwrite", "-n", str(steps), "--device", args.device, *(f"{k}={v}" for k, v in tiny.items()),
               "sds.negative_prompt=blurry", "run.preview_every=0"]
    if args.tiny:
        command += ["schedule.low_resolution=32", "schedule.high_resolution=64", "schedule.low_resolution_steps=1",
                    "appearance.log2_table_size=12", "run.texture_resolution=32", "run.turntable_resolution=32",
                    "run.preview_resolution=32"]
    else:
        command += [f"schedule.low_resolution_steps={steps // 2}"]  # both resolutions of the recipe
    command += list(args.run_option or ())
    began = time.perf_counter()
    ran = _morph(*command)
    result: dict = {"command": "morph " + " ".join(command[:3] + ["…"]), "steps": steps,
                    "run_wall_s": round(time.perf_counter() - began, 2), "exit_code": ran.returncode}
    if ran.returncode:
        result["error"] = (ran.stderr or ran.stdout).strip()[-1500:]
        return result
    result["validators"] = validate_run(folder)
    result["passed"] = all(v.get("passed", True) for v in result["validators"].values())
    return result


def validate_run(folder: Path) -> dict:
    """The CPU tests' checks of a run folder: {validator: {"passed": bool, ...} or {"skipped": reason}}."""
    import numpy as np

    from ..export import error_messages, validate_gltf, validator_unavailable_reason
    from ..io.gltf import read_glb
    from ..io.obj import read_obj
    from ..run.folder import load_run, rebuild_prior
    from ..run.wear import export_view

    record = load_run(folder)
    # a dressed run's files hold the dressed prior's mesh (geometry.wear), hidden body parts as export.hidden_body says
    prior = export_view(rebuild_prior(record), record.config)
    topology = prior.topology
    report: dict = {}

    def check(name: str, fn) -> None:
        try:
            report[name] = fn()
        except Exception as exc:
            report[name] = {"passed": False, "error": f"{type(exc).__name__}: {exc}"[:1000]}

    def obj() -> dict:
        mesh = read_obj(folder / "mesh.obj")
        same = (mesh.polygon_sizes.tolist() == topology.polygon_sizes.tolist()
                and mesh.polygon_vertices.tolist() == topology.polygon_vertices.tolist())
        return {"passed": same, "polygons": len(mesh.polygon_sizes)}

    def glb() -> dict:
        scene = read_glb(folder / "mesh.glb")
        weights = all(np.allclose(p.weights.sum(axis=1), 1.0, atol=1e-5) for p in scene.primitives
                      if topology.is_rigged)
        passed = (len(scene.primitives) == len(topology.udim_tiles) and weights
                  and len(scene.joint_names) == len(topology.joint_names))
        return {"passed": passed, "primitives": len(scene.primitives), "joints": len(scene.joint_names)}

    def khronos() -> dict:
        reason = validator_unavailable_reason(required=False)
        if reason:
            return {"skipped": reason}
        errors = error_messages(validate_gltf(folder / "mesh.glb"))
        return {"passed": not errors, "errors": errors[:10]}

    def usd() -> dict:
        try:
            import pxr  # noqa: F401
        except ImportError as exc:
            return {"skipped": f"needs usd-core ({exc}): pip install usd-core"}
        from ..export import validate_usd

        messages = validate_usd(folder / "mesh.usdc")
        return {"passed": not messages, "errors": messages[:10]}

    def log() -> dict:
        lines = [json.loads(line) for line in (folder / "log.jsonl").read_text().splitlines() if line.strip()]
        finite = all(np.isfinite(line.get("loss", 0.0)) for line in lines)
        return {"passed": bool(lines) and finite, "steps_logged": len(lines),
                "skipped_steps": sum(bool(line.get("skipped")) for line in lines)}

    for name, fn in (("obj_polygons", obj), ("glb_primitives_and_joints", glb), ("gltf_validator", khronos),
                     ("usd_validation", usd), ("log", log)):
        check(name, fn)
    return report


# -- the watcher ---------------------------------------------------------------------------------------

def _write(path: Path, document: dict) -> None:
    from ..atomic import write_text

    write_text(path, json.dumps(document, indent=2, default=str) + "\n")


def _read_events(path: Path, offset: int) -> tuple[list[dict], int]:
    """Complete JSON lines of ``path`` after byte ``offset`` (a line cut by a kill is left for later)."""
    if not path.exists():
        return [], offset
    with path.open("rb") as handle:
        handle.seek(offset)
        data = handle.read()
    events, used = [], 0
    for line in data.split(b"\n")[:-1]:
        used += len(line) + 1
        try:
            events.append(json.loads(line))
        except ValueError:
            continue
    return events, offset + used


def _kill(process: subprocess.Popen) -> None:
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        process.kill()
    process.wait()


def _tail(path: Path, characters: int = 1500) -> str:
    return path.read_text(errors="replace")[-characters:] if path.exists() else ""


def run_tasks(tasks: list[str], args, document: dict, out: Path) -> None:
    """Run ``tasks`` in workers, each within its deadline; record each result in ``document["tasks"]``."""
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    shares = [TASK_SHARES.get(task, OTHER_SUITE_SHARE) for task in tasks]
    total = sum(shares)
    start = time.monotonic()
    deadlines = {task: start + args.budget_s * sum(shares[: i + 1]) / total for i, task in enumerate(tasks)}
    results = document["tasks"]
    pending = list(tasks)
    while pending:
        if time.monotonic() >= start + args.budget_s:
            for task in pending:
                results[task] = {"skipped": f"the {args.budget_s:g} s budget was spent before it started"}
            break
        events_path = work / f"events-{len(results)}.jsonl"
        events_path.unlink(missing_ok=True)
        log = (work / "worker.log").open("a")
        command = [sys.executable, "-m", "morph.bench.gpu_check", "--worker", "--tasks", ",".join(pending),
                   "--events", str(events_path), "--device", args.device, "--work", str(work),
                   *(["--tiny"] if args.tiny else []), *(f"--run-option={o}" for o in args.run_option or ())]
        process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        offset, current, killed = 0, None, False
        while True:
            finished = process.poll() is not None
            events, offset = _read_events(events_path, offset)
            for event in events:
                if event["event"] == "environment":
                    document.setdefault("environment", event["environment"])
                elif event["event"] == "start":
                    current = event["task"]
                elif event["event"] == "done":
                    results[event["task"]] = event["result"]
                    current = None
                    document["headline"] = headline(document)
                    _write(out, document)
            if finished:
                break
            task = current or next((t for t in pending if t not in results), None)
            if task is not None and time.monotonic() > deadlines[task]:
                _kill(process)
                killed = True
                results[task] = {"timed_out": True, "deadline_s": round(deadlines[task] - start, 1),
                                 "log_tail": _tail(work / "worker.log", 800)}
                break
            time.sleep(_POLL_S)
        log.close()
        unfinished = current or next((t for t in pending if t not in results), None)
        if not killed and unfinished:  # the worker died inside a task (or before the first): not again
            results[unfinished] = {"error": f"the worker exited with {process.returncode}",
                                   "log_tail": _tail(work / "worker.log")}
        pending = [task for task in pending if task not in results]
        document["headline"] = headline(document)
        _write(out, document)


def _get(document: dict, *keys):
    value = document
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    return value


def headline(document: dict) -> dict:
    """The numbers to report, gathered from the tasks' results (None where a task gave none)."""
    tasks = document.get("tasks", {})
    recipe = tasks.get("recipe", {})
    peaks = [_get(recipe, label, "peak_memory_allocated_GiB") for label in recipe if label.endswith("px")]
    peaks = [peak for peak in peaks if peak is not None]
    minutes = _get(recipe, "projected_run", "minutes")
    high = next((recipe[label] for label in sorted(recipe) if label.endswith("px") and label != "64px"), {})
    vae = {mode: {"forward_backward_ms": _get(part, "forward_backward", "median_ms"),
                  "relative_error_ordinary": _get(part, "ordinary", "relative_error"),
                  "relative_error_below_fp16": _get(part, "below_fp16", "relative_error"),
                  "zero_fraction_below_fp16": _get(part, "below_fp16", "zero_fraction"),
                  "peak_memory_allocated_GiB": _get(part, "peak_memory_allocated_GiB")}
           for mode, part in (_get(tasks, "vae_precision", "modes") or {}).items()}
    return {
        "device": _get(document, "environment", "summary"),
        "projected_7000_step_minutes": minutes, "target_minutes": TARGET_MINUTES,
        "within_time_target": None if minutes is None else minutes <= TARGET_MINUTES,
        "peak_memory_GiB": max(peaks) if peaks else None, "target_peak_memory_GiB": TARGET_PEAK_GIB,
        "within_memory_target": max(peaks) <= TARGET_PEAK_GIB if peaks else None,
        "step_ms": {label: _get(recipe, label, "step_ms") for label in recipe if label.endswith("px")},
        "stages_ms_high_resolution": high.get("stages_ms"),
        "syncs_per_step": _get(high, "syncs_per_step", "total"),
        "syncs_per_step_on_an_accelerator": _get(high, "syncs_per_step", "on_an_accelerator", "total"),
        "agreement": {
            "rasterizer_same_triangle_fraction_of_covered": _get(tasks, "checks", "rasterizer",
                                                                 "same_triangle_fraction_of_covered"),
            "rasterizer_max_depth_difference": _get(tasks, "checks", "rasterizer", "max_depth_difference"),
            "gl_renderer": _get(tasks, "checks", "moderngl", "gl_renderer")
            or _get(tasks, "checks", "moderngl", "error"),
            "gl_on_nvidia": _get(tasks, "checks", "moderngl", "nvidia"),
            "hash_grid_backend": _get(tasks, "checks", "hash_grid", "backend"),
            "hash_grid_agrees_with_torch_ops": _get(tasks, "checks", "hash_grid", "agree"),
            "field_backends": {name: {"runs": part.get("runs"), "agrees": part.get("agrees")}
                               for name, part in (_get(tasks, "checks", "field", "backends") or {}).items()},
            "field_backends_agree": _get(tasks, "checks", "field", "agrees"),
        },
        "vae_precision": vae, "autocast_time_ratio_to_fp32": _get(tasks, "vae_precision", "autocast_time_ratio_to_fp32"),
        "run_check_passed": _get(tasks, "run_check", "passed"),
        "run_check_validators": {name: ("passed" if part.get("passed") else part.get("skipped") and
                                        f"skipped: {part['skipped']}" or "failed")
                                 for name, part in (_get(tasks, "run_check", "validators") or {}).items()},
        "tasks_not_finished": sorted(name for name, part in tasks.items()
                                     if part.get("timed_out") or "error" in part
                                     or str(part.get("skipped", "")).startswith("the ")),
    }


def _task_list(device: str, chosen: str | None) -> list[str]:
    if chosen:
        return [task for task in chosen.split(",") if task]
    from .suites import available_suites

    suites = [name for name, suite in available_suites().items() if device in suite.devices]
    if device == "cpu":  # the CPU-only suites say nothing about a GPU: the dry run keeps to the GPU's
        suites = [name for name in suites if "cuda" in available_suites()[name].devices]
    ordered = [task for task in TASK_SHARES if task in suites or task == "run_check"]
    return ordered + [name for name in suites if name not in ordered]


def _nvidia_smi() -> str | None:
    if shutil.which("nvidia-smi") is None:
        return None
    result = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total,driver_version,clocks.sm,clocks.max.sm",
                             "--format=csv,noheader"], capture_output=True, text=True, check=False)
    return result.stdout.strip() or result.stderr.strip()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m morph.bench.gpu_check", description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cuda", choices=("cuda", "cpu"))
    parser.add_argument("--budget-s", type=float, default=DEFAULT_BUDGET_S, help="for all tasks together")
    parser.add_argument("--out", type=Path, default=Path("gpu-check.json"))
    parser.add_argument("--work", type=Path, default=None, help="scratch folder (default: beside --out)")
    parser.add_argument("--tiny", action="store_true", help="tiny models and sizes: the CPU dry run")
    parser.add_argument("--tasks", default=None, help="comma-separated subset (default: all, in order)")
    parser.add_argument("--kit", type=Path, default=None, help="the kit folder: its kit.json goes into the document")
    parser.add_argument("--run-option", action="append", help="extra KEY=VALUE override for the morph run")
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--events", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    args.work = str(args.work or args.out.parent / "gpu-check-work")
    if args.worker:
        return _worker(args)
    tasks = _task_list(args.device, args.tasks)
    document: dict = {"check": "morph GPU check", "device": args.device, "tiny": args.tiny,
                      "budget_s": args.budget_s, "tasks_planned": tasks, "nvidia_smi": _nvidia_smi(), "tasks": {}}
    if args.kit is not None:
        for name in ("kit.json", "pip-check.txt"):
            path = args.kit / name
            if path.is_file():
                document[name.split(".")[0].replace("-", "_")] = (json.loads(path.read_text()) if name.endswith(".json")
                                                                  else path.read_text()[-3000:])
    began = time.perf_counter()
    _write(args.out, document)
    run_tasks(tasks, args, document, args.out)
    document["wall_s"] = round(time.perf_counter() - began, 1)
    document["headline"] = headline(document)
    _write(args.out, document)
    print(json.dumps(document["headline"], indent=2, default=str))
    print(f"gpu-check: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
