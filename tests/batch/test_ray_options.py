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
