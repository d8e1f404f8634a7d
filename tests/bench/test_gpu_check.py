"""``python -m morph.bench.gpu_check``: time-boxed tasks, one JSON rewritten after each, the headline.

The CPU dry run (``--device cpu --tiny``) runs the code path the GPU machine runs: the worker,
the deadlines, the VAE precision suite and a tiny-model ``morph run`` through the validators.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from morph.bench.gpu_check import headline


def _check(tmp_path, *arguments: str, timeout: float = 600) -> dict:
    out = tmp_path / "gpu-check.json"
    result = subprocess.run([sys.executable, "-m", "morph.bench.gpu_check", "--device", "cpu", "--out", str(out),
                             *arguments], capture_output=True, text=True, timeout=timeout, check=False)
    assert result.returncode == 0, result.stderr[-3000:]
    return json.loads(out.read_text())


def test_a_task_past_its_deadline_is_killed_and_recorded(tmp_path) -> None:
    # 1 s for all: the worker cannot even import torch in time; the document still says what happened
    document = _check(tmp_path, "--tasks", "sds,render", "--budget-s", "1", timeout=60)
    assert document["tasks"]["sds"]["timed_out"] is True and document["tasks"]["sds"]["deadline_s"] < 1
    render = document["tasks"]["render"]  # killed in its own worker, or never begun
    assert render.get("timed_out") or render["skipped"] == "the 1 s budget was spent before it started"
    assert document["headline"]["tasks_not_finished"] == ["render", "sds"]
    assert document["tasks_planned"] == ["sds", "render"]


def test_a_worker_that_dies_is_recorded_once_per_task(tmp_path) -> None:
    # a worker that cannot start (here: an unknown device for its bench) is not restarted in a loop
    out = tmp_path / "gpu-check.json"
    work = tmp_path / "work"
    work.mkdir()
    (work / "worker.log").write_text("")
    from types import SimpleNamespace

    from morph.bench.gpu_check import run_tasks

    args = SimpleNamespace(work=str(work), budget_s=60.0, device="no-such-device", tiny=False, run_option=None)
    document = {"tasks": {}}
    run_tasks(["sds"], args, document, out)
    assert "invalid choice: 'no-such-device'" in document["tasks"]["sds"]["log_tail"]
    assert document["tasks"]["sds"]["error"] == "the worker exited with 2"
    assert json.loads(out.read_text())["tasks"]["sds"]["error"] == "the worker exited with 2"


def test_the_headline_gathers_the_numbers_to_report() -> None:
    document = {"environment": {"summary": "NVIDIA H100 80GB HBM3 · torch 2.11.0"}, "tasks": {
        "recipe": {"64px": {"step_ms": 20.0, "peak_memory_allocated_GiB": 6.5},
                   "256px": {"step_ms": 40.0, "peak_memory_allocated_GiB": 9.25, "stages_ms": {"render": 3.0},
                             "syncs_per_step": {"total": 4, "on_an_accelerator": {"total": 1}}},
                   "projected_run": {"minutes": 4.5}},
        "checks": {"rasterizer": {"same_triangle_fraction_of_covered": 0.9995}, "moderngl": {
            "gl_renderer": "NVIDIA H100/PCIe/SSE2", "nvidia": True}, "hash_grid": {"backend": "triton", "agree": True},
            "field": {"agrees": True, "backends": {"triton": {"runs": "triton", "agrees": True}}}},
        "run_check": {"passed": True, "validators": {"usd_validation": {"passed": True},
                                                     "gltf_validator": {"skipped": "no Node.js"}}},
        "sds": {"timed_out": True}}}
    line = headline(document)
    assert line["projected_7000_step_minutes"] == 4.5 and line["within_time_target"] is True
    assert line["peak_memory_GiB"] == 9.25 and line["within_memory_target"] is True
    assert line["step_ms"] == {"64px": 20.0, "256px": 40.0} and line["stages_ms_high_resolution"] == {"render": 3.0}
    assert line["syncs_per_step"] == 4 and line["syncs_per_step_on_an_accelerator"] == 1
    agreement = line["agreement"]
    assert agreement["gl_on_nvidia"] is True and agreement["field_backends_agree"] is True
    assert agreement["hash_grid_backend"] == "triton" and agreement["hash_grid_agrees_with_torch_ops"] is True
    assert agreement["field_backends"] == {"triton": {"runs": "triton", "agrees": True}}
    assert line["run_check_validators"] == {"usd_validation": "passed", "gltf_validator": "skipped: no Node.js"}
    assert line["tasks_not_finished"] == ["sds"]
    assert headline({"tasks": {}})["projected_7000_step_minutes"] is None  # nothing finished: no numbers


@pytest.mark.slow  # the VAE precision suite and a 2-step tiny-model run with a 16-shape body prior (~70 s)
def test_the_cpu_dry_run_measures_precision_and_validates_a_run(tmp_path) -> None:
    document = _check(tmp_path, "--tiny", "--tasks", "vae_precision,run_check", "--budget-s", "500",
                      "--run-option", "geometry.num_shapes=16", "--run-option", "geometry.num_components=8")
    modes = document["tasks"]["vae_precision"]["modes"]
    assert modes["model"]["below_fp16"]["zero_fraction"] == 1.0  # plain fp16: the small gradient is gone
    assert modes["fp32"]["below_fp16"]["relative_error"] < 1e-4 and modes["fp32"]["below_fp16"]["zero_fraction"] == 0
    assert modes["autocast"]["below_fp16"]["relative_error"] < 0.1
    run = document["tasks"]["run_check"]
    assert run["exit_code"] == 0 and run["passed"], run
    assert run["validators"]["usd_validation"] == {"passed": True, "errors": []}
    assert run["validators"]["obj_polygons"]["passed"] and run["validators"]["log"]["steps_logged"] == 2
    line = document["headline"]
    assert line["run_check_passed"] is True and line["tasks_not_finished"] == []
    assert set(line["vae_precision"]) == {"fp32", "autocast", "model"}
