"""``morph batch --ray`` on a local Ray instance (2 CPUs, no GPU): real tiny runs on Ray actors."""

from __future__ import annotations

import os

import pytest

from morph.batch import RayExecutor, run_batch

from .helpers import KILL_MARKER_ENV, TINY_OVERRIDES, assert_every_row_complete_once, index_records, write_prompts

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def kill_marker(kill_hook_site, tmp_path_factory):
    """A Ray instance whose workers load the kill hook; creating the returned path arms it once."""
    import ray

    marker = tmp_path_factory.mktemp("ray-kill") / "kill-once"
    python_path = os.pathsep.join(p for p in (str(kill_hook_site), os.environ.get("PYTHONPATH", "")) if p)
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING",
             runtime_env={"env_vars": {"PYTHONPATH": python_path, KILL_MARKER_ENV: str(marker)}})
    yield marker
    ray.shutdown()


def test_cli_ray_local_on_a_machine_without_a_gpu_needs_no_gpu_option(tmp_path, tiny_models):
    """``morph batch --ray local`` with the defaults: the workers ask for no GPU on a GPU-less machine."""
    from typer.testing import CliRunner

    from morph_cli.app import app

    dotlist = [item for item in TINY_OVERRIDES if not item.startswith(("geometry.name", "diffusion.name"))]
    dotlist = [item for item in dotlist if item != "run.device=cpu"]  # the default, auto, as a user has it
    prompts = write_prompts(tmp_path / "prompts.txt", ["a knight", "a horse"])
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["batch", str(prompts), "-o", str(out), "--ray", "local", "--geom", "example",
                                      "--diffusion", "sd15", "--diffusion-path", str(tiny_models.sd15), *dotlist])
    assert result.exit_code == 0, result.output
    assert "2 made, 0 skipped, 0 failed" in result.output and "0 GPU" in result.output
    assert_every_row_complete_once(out, ["0000-a-knight", "0001-a-horse"])


def test_six_prompts_make_six_folders_on_two_workers_and_a_rerun_skips_them(tmp_path, tiny_resolve, kill_marker):
    prompts = ["a knight", "a horse", "a small boat", "a tower", "a lamp", "a tree"]
    names = [f"{i:04d}-{p.replace(' ', '-')}" for i, p in enumerate(prompts)]
    out = tmp_path / "out"
    summary = run_batch(write_prompts(tmp_path / "prompts.txt", prompts), out, resolve=tiny_resolve,
                        executor=RayExecutor(num_gpus=0), progress=False)
    assert summary.counts == {"rows": 6, "made": 6, "skipped": 0, "failed": 0}
    assert_every_row_complete_once(out, names)
    records = index_records(out)
    assert sorted(r["row"] for r in records) == list(range(6)) and {r["attempt"] for r in records} == {1}
    workers = {r["worker"] for r in records}
    assert len(workers) == 2 and all(w.split(":")[-1].isdigit() for w in workers)
    assert all(w.split(":")[-1] != str(os.getpid()) for w in workers)  # rows ran in worker processes
    # weights are loaded once per worker: geometry, renderer and diffusion for its first row only
    for worker in workers:
        built = [r["plugins_built"] for r in records if r["worker"] == worker]
        assert built[0] == 3 and all(count == 0 for count in built[1:])

    again = run_batch(tmp_path / "prompts.txt", out, resolve=tiny_resolve, executor=RayExecutor(num_gpus=0),
                      progress=False)
    assert again.counts == {"rows": 6, "made": 0, "skipped": 6, "failed": 0}
    assert len(index_records(out)) == 6


def test_a_killed_worker_and_a_raising_row_fail_alone_and_a_rerun_completes_every_row(tmp_path, tiny_resolve,
                                                                                       kill_marker):
    prompts = tmp_path / "prompts.csv"
    prompts.write_text(f"prompt,diffusion.model\na knight,\na horse,\na boat,{tmp_path / 'no-weights'}\na tower,\n")
    names = ["0000-a-knight", "0001-a-horse", "0002-a-boat", "0003-a-tower"]
    out = tmp_path / "out"
    kill_marker.touch()  # the first worker to reach step 1 of a row SIGKILLs itself
    summary = run_batch(prompts, out, resolve=tiny_resolve, executor=RayExecutor(num_gpus=0), retries=0,
                        progress=False)
    assert not kill_marker.exists()
    failed = {row.name: row.error for row in summary.failed}
    assert len(failed) == 2 and "no-weights" in failed.pop("0002-a-boat")
    (killed, error), = failed.items()
    assert killed in ("0000-a-knight", "0001-a-horse") and error.startswith("worker died")
    assert (out / killed / "checkpoint.pt").is_file() and not (out / killed / "run.json").exists()
    assert summary.counts["made"] == 2

    prompts.write_text("prompt,diffusion.model\na knight,\na horse,\na boat,\na tower,\n")  # the user fixes the file
    summary = run_batch(prompts, out, resolve=tiny_resolve, executor=RayExecutor(num_gpus=0, workers=1),
                        retries=0, progress=False)
    assert summary.counts == {"rows": 4, "made": 2, "skipped": 2, "failed": 0}
    assert_every_row_complete_once(out, names)
    last = {r["name"]: r for r in index_records(out)}
    assert last[killed]["resumed"] is True and last["0002-a-boat"]["resumed"] is False
