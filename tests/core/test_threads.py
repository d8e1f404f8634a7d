"""CPU threads: the wait policy set before torch loads, the default count, ``run.threads`` / ``--threads``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from morph.errors import ConfigError
from morph.threads import QUIET_OPENMP_ENV, available_cpus, configure_threads, prepare_environment

_PROBE = """
import json, os, sys
cpus = json.loads(sys.argv[1])
if cpus:
    os.sched_setaffinity(0, cpus)
import morph_cli  # what the `morph` command imports first
loaded_before = "torch" in sys.modules
from morph.threads import configure_threads
import torch
used = configure_threads(int(sys.argv[2]))
print(json.dumps({"wait": os.environ.get("OMP_WAIT_POLICY"), "torch_loaded_first": loaded_before, "used": used,
                  "torch": torch.get_num_threads()}))
"""


def _probe(requested: int = 0, cpus: list[int] | None = None, **env: str) -> dict:
    environ = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS",
                                                                "MKL_NUM_THREADS", "OMP_WAIT_POLICY")}
    result = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(cpus or []), str(requested)],
                            capture_output=True, text=True, env={**environ, **env}, check=True)
    return json.loads(result.stdout)


@pytest.mark.slow
def test_the_cli_makes_idle_openmp_threads_sleep_before_torch_loads_unless_the_user_chose():
    probe = _probe()
    assert probe["wait"] == "PASSIVE" and probe["torch_loaded_first"] is False
    assert _probe(OMP_WAIT_POLICY="ACTIVE")["wait"] == "ACTIVE"


def test_prepare_environment_keeps_what_the_user_set():
    environ = {"OMP_WAIT_POLICY": "ACTIVE"}
    assert prepare_environment(environ) == {k: v for k, v in QUIET_OPENMP_ENV.items() if k != "OMP_WAIT_POLICY"}
    assert environ["OMP_WAIT_POLICY"] == "ACTIVE"


@pytest.mark.slow
@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or available_cpus() < 2, reason="needs 2 usable CPUs")
def test_default_threads_follow_the_cpus_this_process_may_use_and_omp_num_threads():
    assert _probe(cpus=[0]) | {"wait": None} == {"wait": None, "torch_loaded_first": False, "used": 1, "torch": 1}
    both = _probe(cpus=[0, 1])
    assert (both["used"], both["torch"]) == (2, 2)
    assert _probe(OMP_NUM_THREADS="1", cpus=[0, 1])["torch"] == 1
    assert _probe(requested=1, cpus=[0, 1])["torch"] == 1  # run.threads wins over the CPUs


def test_negative_threads_are_refused_with_the_fix():
    with pytest.raises(ConfigError, match=r"run.threads=-2: pass 0 \(auto"):
        configure_threads(-2)


@pytest.mark.slow
def test_run_threads_sizes_the_thread_pool_of_a_run(tiny_plugins, tmp_path):
    from morph.run import resolve_config
    from morph.run.engine import run

    before = torch.get_num_threads()
    try:
        config = resolve_config(None, ["geometry.name=tiny", "diffusion.name=fake", "run.prompt=a box",
                                       "optim.iterations=1", "run.device=cpu", "schedule.low_resolution=16",
                                       "schedule.high_resolution=16", "run.texture_resolution=16",
                                       "run.turntable_resolution=16", "run.preview_every=0", "run.threads=2",
                                       f"run.output={tmp_path / 'run'}"])
        run(config, progress=False)
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)


def test_cli_threads_option_is_run_threads_and_a_bad_count_fails_before_any_folder(monkeypatch, capsys, tmp_path,
                                                                                   tiny_plugins):
    from morph_cli.app import main

    def morph(*args: str) -> int:
        monkeypatch.setattr(sys, "argv", ["morph", *args])
        with pytest.raises(SystemExit) as exit_info:
            main()
        return exit_info.value.code or 0

    assert morph("run", "--print-config", "--threads", "3", "-p", "a lamp", "--geom", "tiny",
                 "--diffusion", "fake") == 0
    assert "threads: 3" in capsys.readouterr().out
    out = tmp_path / "run"
    assert morph("run", "--threads", "-1", "-p", "a lamp", "--geom", "tiny", "--diffusion", "fake",
                 "-o", str(out)) == 1
    message = " ".join(capsys.readouterr().err.split())
    assert "run.threads=-1" in message and "Traceback" not in message and not out.exists()
