"""The kernel registry: registration rules, the one dispatch, the one switch to the references."""

from __future__ import annotations

import pytest
import torch

from morph import kernels
from morph.errors import ConfigError, KernelRegistrationError


def _double(x: torch.Tensor) -> torch.Tensor:
    return x * 2


def _compiled_double(x: torch.Tensor) -> torch.Tensor:
    return x + x


def test_a_kernel_without_its_equivalence_test_case_cannot_be_registered():
    with pytest.raises(KernelRegistrationError, match="'double' has no equivalence test case: pass case="):
        kernels.register(kernels.Kernel("double", reference=_double, cpu=_compiled_double, case=None))
    assert "double" not in kernels.registered()


@pytest.fixture
def double_op():
    from morph.kernels import registry

    entry = kernels.register(kernels.Kernel(
        "test_double", reference=_double, cpu=_compiled_double, dtypes=(torch.float32,),
        case=lambda: kernels.KernelCase(args=(torch.ones(3),))))
    yield entry
    registry._registry.pop("test_double")


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_the_dispatch_picks_the_cpu_kernel_where_it_serves_and_the_reference_elsewhere(double_op):
    assert kernels.implementation("test_double", torch.ones(3)) is _compiled_double
    assert kernels.implementation("test_double", torch.ones(3, dtype=torch.float64)) is _double  # not its dtype
    assert kernels.resolve("test_double", "cuda", torch.float32) == "reference"  # no CUDA kernel
    assert kernels.resolve("test_double", "cpu", torch.float32, choice="reference") == "reference"
    with kernels.torch_formulations():
        assert kernels.implementation("test_double", torch.ones(3)) is _double
    with kernels.kernel_selection("reference"):
        assert kernels.resolve("test_double", "cpu", torch.float32) == "reference"
    with kernels.kernel_selection("auto"):
        assert kernels.resolve("test_double", "cpu", torch.float32) == "cpu"


def test_a_forced_kernel_that_is_not_registered_is_a_config_error(double_op):
    with pytest.raises(ConfigError, match="the cuda kernel of 'test_double' is not available"):
        kernels.resolve("test_double", "cuda", torch.float32, choice="cuda")
    with pytest.raises(ConfigError, match="no kernel op 'nothing' is registered"):
        kernels.implementation("nothing", torch.ones(1))


def test_run_kernels_accepts_auto_and_reference_only():
    with pytest.raises(ConfigError, match=r"run.kernels='fast': use auto .* or reference"):
        kernels.check_selection("fast")
    kernels.check_selection("auto")
    kernels.check_selection("reference")


def test_every_registered_kernel_names_its_compiled_modules():
    import importlib

    for op, entry in kernels.registered().items():
        assert entry.modules, op
        for name in entry.modules:
            assert name.split(".")[1] == "kernels" or name.startswith("morph_renderers"), name
            importlib.import_module(name)
