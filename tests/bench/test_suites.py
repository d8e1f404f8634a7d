"""``morph bench``: suites from the core and from plugins (the ``morph_bench_suites`` hook), one JSON."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import torch
from typer.testing import CliRunner

from morph.bench import BenchSuite, available_suites, run_suites
from morph.errors import ConfigError, PluginError
from morph.hooks import get_plugin_manager, hookimpl

BENCH = Path(__file__).parents[2] / "core" / "morph" / "bench"


class _Contributes:
    """A morph.hooks plugin adding two suites: one that reports its arguments, one that fails."""

    def __init__(self, *suites: BenchSuite) -> None:
        self.suites = list(suites)

    @hookimpl
    def morph_bench_suites(self):
        return self.suites


@pytest.fixture
def contribute():
    manager, added = get_plugin_manager(), []

    def add(*suites: BenchSuite):
        plugin = _Contributes(*suites)
        manager.register(plugin)
        added.append(plugin)
    yield add
    for plugin in added:
        manager.unregister(plugin)


def _echo(device, options):
    return {"device": device, "options": options}


def _broken(device, options):
    raise RuntimeError("no such kernel")


def test_a_plugin_suite_runs_and_a_failing_suite_is_recorded(contribute):
    contribute(BenchSuite("echo", _echo), BenchSuite("broken", _broken), BenchSuite("gpu-only", _echo, ("cuda",)))
    assert {"echo", "broken", "gpu-only", "run", "render"} <= set(available_suites())
    document = run_suites(["broken", "echo"], "cpu", {"repeats": "2"})
    assert document["broken"]["error"] == "RuntimeError: no such kernel"
    assert document["echo"]["device"] == "cpu" and document["echo"]["options"] == {"repeats": "2"}
    assert document["echo"]["suite_wall_s"] >= 0 and "peak_memory_allocated_GiB" not in document["echo"]
    assert "torch" in document["environment"]["summary"] and document["environment"]["device"] == "cpu"
    json.dumps(document)  # one JSON document


def test_a_suite_needing_a_missing_package_is_skipped_with_the_reason(contribute):
    # a lean install (the GPU-check kit) may leave a package out: its suites say so, the rest run
    contribute(BenchSuite("usd", _broken, requires=(("morph_no_such_module", "usd-core"),)), BenchSuite("echo", _echo))
    document = run_suites(["usd", "echo"], "cpu")
    assert document["usd"] == {"skipped": "needs usd-core (module morph_no_such_module is not installed): "
                                          "pip install usd-core"}
    assert document["echo"]["device"] == "cpu"
    assert available_suites()["export"].missing() is None  # installed here


def test_the_default_suites_follow_the_device(contribute, monkeypatch):
    contribute(BenchSuite("gpu-only", _echo, ("cuda",)))
    chosen = []
    monkeypatch.setattr("morph.bench.suites._run_one", lambda suite, device, options: chosen.append(suite.name) or {})
    document = run_suites(None, "cpu", {})
    assert "gpu-only" not in chosen and "run" in chosen and "startup" in chosen
    assert document["skipped_suites"]["gpu-only"] == "measures cuda only"


def test_two_suites_of_one_name_and_unknown_names_are_refused(contribute):
    contribute(BenchSuite("run", _echo))
    with pytest.raises(PluginError, match="two benchmark suites are named 'run'"):
        available_suites()


def test_an_unknown_suite_or_device_names_the_choices():
    with pytest.raises(ConfigError, match="unknown benchmark suite.*nosuch.*available: startup"):
        run_suites(["nosuch"], "cpu")
    with pytest.raises(ConfigError, match="cpu, cuda"):
        run_suites(["sds"], "tpu")


def test_morph_diffusion_contributes_its_suites():
    pytest.importorskip("morph_diffusion")
    suites = available_suites()
    assert {"diffusion", "recipe"} <= set(suites)
    skipped = suites["recipe"].run("cpu", {})
    assert "recipe_on_cpu=true" in skipped["skipped"]  # 4 minutes a step: only when asked


@pytest.mark.parametrize("path", sorted(BENCH.glob("*.py")), ids=lambda path: path.name)
def test_the_core_benchmarks_import_no_plugin(path):
    plugins = {"morph_body", "morph_diffusion", "morph_ictface", "morph_metrics", "morph_renderers"}
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        assert not {n.split(".")[0] for n in names} & plugins, f"{path.name} imports {names}"


@pytest.mark.slow  # a few engine steps at 64² and 256² plus a tiny MVDream recipe (~30 s on 2 busy cores)
def test_morph_bench_writes_one_json_with_stages_and_projection(tmp_path):
    pytest.importorskip("morph_diffusion")
    from morph_cli.app import app

    output = tmp_path / "bench.json"
    result = CliRunner().invoke(app, ["bench", "run", "recipe", "--quick", "--json", str(output),
                                      "--option", "geometry=tiny", "--option", "repeats=1",
                                      "--option", "recipe_on_cpu=true", "--option", "mvdream=tiny"])
    assert result.exit_code == 0, result.output
    document = json.loads(output.read_text())
    assert document["environment"]["summary"].startswith("no CUDA device") or "NVIDIA" in document["environment"]["summary"]
    for resolution in ("64px", "256px"):
        stages = document["run"][resolution]["stages_ms"]
        assert set(stages) == {"prior", "render", "field", "objective", "objective_backward", "backward",
                               "optimizer"}
        assert document["run"][resolution]["syncs_per_step"]["outside_render_layer_and_cpu_only_code"] == 1
    recipe = document["recipe"]
    assert recipe["prior"].startswith("tiny") and "mvdream, tiny" in recipe["diffusion"]
    projected = recipe["projected_run"]
    assert projected["iterations"] == 7000 and projected["low_resolution_steps"] == 500
    expected = (500 * recipe["64px"]["step_ms"] + 6500 * recipe["256px"]["step_ms"]) / 1e3
    assert projected["seconds"] == pytest.approx(expected, rel=1e-3)


def test_the_checks_compare_the_field_kernel_with_torch_ops():
    checks = run_suites(["checks"], "cpu")["checks"]
    field = checks["field"]
    assert field["points"] > 1000 and field["agrees"], field  # numba (or torch ops) vs the torch reference
    assert "encoding.table" in field["backends"]["auto"]["gradient_max_relative_difference"]
    # moderngl's parts hold an error string where EGL is missing, never an exception
    if "error" not in checks["moderngl"]:
        assert checks["moderngl"]["gl_renderer"] not in ("", "unknown")
    if "error" not in checks["rasterizer"]:
        assert checks["rasterizer"]["same_triangle_fraction"] > 0.99
    else:
        assert isinstance(checks["rasterizer"]["error"], str)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message for machines without CUDA")
def test_bench_on_cuda_without_cuda_says_what_to_install(tmp_path):
    from morph_cli.app import app

    result = CliRunner().invoke(app, ["bench", "--device", "cuda", "--json", str(tmp_path / "b.json")])
    assert isinstance(result.exception, ConfigError)  # the CLI's main() prints it as one line, exit 1
    assert "no CUDA device" in str(result.exception) and "--device cpu" in str(result.exception)
    assert not (tmp_path / "b.json").exists()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_the_cuda_path_agrees_with_the_cpu_path():
    document = run_suites(["checks", "sds"], "cuda", {"quick": True})
    checks = document["checks"]
    assert checks["rasterizer"]["same_triangle_fraction"] > 0.999, checks["rasterizer"]
    assert checks["field"]["agrees"], checks["field"]
    assert document["sds"]["peak_memory_allocated_GiB"] > 0 and "error" not in document["sds"]
