"""What a Ray worker asks for, and how many of them a cluster holds (no Ray instance needed)."""

from __future__ import annotations

import pytest

from morph.batch.ray_executor import RayExecutor
from morph.errors import ConfigError, MorphError


def test_cpu_and_gpu_in_resources_json_become_the_workers_cpus_and_gpus():
    executor = RayExecutor(num_gpus=1, resources={"CPU": 4, "GPU": 0.5, "A100": 1})
    assert (executor.num_cpus, executor.num_gpus, executor.resources) == (4.0, 0.5, {"A100": 1})


def test_default_worker_count_is_what_the_cluster_fits_now():
    cluster = {"CPU": 64.0, "GPU": 8.0, "A100": 4.0}
    assert RayExecutor(num_gpus=1)._fitting_workers(cluster) == 8
    assert RayExecutor(num_gpus=0.5)._fitting_workers(cluster) == 16
    assert RayExecutor(num_gpus=1, resources={"A100": 1})._fitting_workers(cluster) == 4
    assert RayExecutor(num_gpus=0, resources={"CPU": 8})._fitting_workers(cluster) == 8
    with pytest.raises(MorphError, match=r"too little for one worker .*--num-gpus-per-task"):
        RayExecutor(num_gpus=1)._fitting_workers({"CPU": 2.0})


@pytest.mark.parametrize("kwargs, message", [
    ({"num_gpus": -1}, "0 or more"),
    ({"resources": {"A100": "one"}}, "resource 'A100' asks for 'one'"),
    ({"workers": 0}, "at least one worker"),
])
def test_bad_requests_are_refused_before_connecting(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        RayExecutor(**kwargs)


def test_by_default_a_worker_asks_for_a_gpu_only_where_the_cluster_has_one_and_the_device_can_use_it():
    no_gpu = {"CPU": 2.0, "GPU": 0.0}
    assert RayExecutor().default_gpus(no_gpu) == 0.0
    assert RayExecutor()._fitting_workers(no_gpu) == 2  # one worker per CPU, not "too little"
    assert RayExecutor().default_gpus({"CPU": 64.0, "GPU": 8.0}) == 1.0
    assert RayExecutor()._fitting_workers({"CPU": 64.0, "GPU": 8.0}) == 8
    assert RayExecutor(device="cpu").default_gpus({"CPU": 64.0, "GPU": 8.0}) == 0.0
    # an explicit CUDA device on a cluster without GPUs is refused with the fix, not run on the CPU
    with pytest.raises(MorphError, match=r"too little for one worker .*--num-gpus-per-task"):
        RayExecutor(device="cuda")._fitting_workers(no_gpu)
    assert RayExecutor(num_gpus=0.5).default_gpus(no_gpu) == 0.0 and RayExecutor(num_gpus=0.5).num_gpus == 0.5


def test_worker_threads_follow_its_cpus_and_idle_threads_sleep_unless_the_user_says_otherwise():
    env = RayExecutor(num_gpus=0, resources={"CPU": 4}).worker_runtime_env()["env_vars"]
    assert env["OMP_NUM_THREADS"] == "4" and env["OMP_WAIT_POLICY"] == "PASSIVE"
    assert RayExecutor(num_cpus=0.5).worker_runtime_env()["env_vars"]["OMP_NUM_THREADS"] == "1"
    user = {"env_vars": {"OMP_NUM_THREADS": "2", "HF_HOME": "/shared/hf"}, "pip": ["extra"]}
    runtime_env = RayExecutor(resources={"CPU": 8}, runtime_env=user).worker_runtime_env()
    assert runtime_env["pip"] == ["extra"] and runtime_env["env_vars"]["HF_HOME"] == "/shared/hf"
    assert runtime_env["env_vars"]["OMP_NUM_THREADS"] == "2"
    assert user == {"env_vars": {"OMP_NUM_THREADS": "2", "HF_HOME": "/shared/hf"}, "pip": ["extra"]}  # not mutated
