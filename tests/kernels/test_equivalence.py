"""Every registered kernel against its torch reference, generated from the registry.

For each op (the core's and the ``torch`` renderer's): values and gradients of the CPU kernel
against the reference on the registration's own test case, within its stated tolerances, and,
where the registration claims it, the same bits with 1 and 2 threads; on a CUDA machine with
triton, the CUDA kernels the same way (the Triton kernels also run interpreted on the CPU in
``tests/render/test_field_triton.py``). A kernel cannot be registered without a case
(``test_registry.py``), so none escapes this file.
"""

from __future__ import annotations

import pytest
import torch

import morph_renderers.torch_raster  # noqa: F401  (registers the op "rasterize")
from morph import kernels

OPS = sorted(kernels.registered())
needs_numba = pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")


def _run(entry: kernels.Kernel, case: kernels.KernelCase, function) -> list[torch.Tensor]:
    """The case's output tensors, then the gradients of a fixed weighted sum of the float ones."""
    outputs = case.tensors(function(*case.args))
    leaves = [case.args[i] for i in case.grad] + list(case.parameters)
    floats = [o for o in outputs if o.is_floating_point() and o.requires_grad]
    gradients: list[torch.Tensor] = []
    if leaves:
        assert floats, f"{entry.op}: nothing differentiable to compare"
        generator = torch.Generator().manual_seed(11)
        loss = sum((o * torch.randn(o.shape, generator=generator, dtype=o.dtype)).sum() for o in floats)
        gradients = [g if g is not None else torch.zeros_like(leaf)
                     for g, leaf in zip(torch.autograd.grad(loss, leaves, allow_unused=True), leaves)]
    return [o.detach() for o in outputs] + gradients


def _close(ours: torch.Tensor, theirs: torch.Tensor, case: kernels.KernelCase) -> bool:
    if ours.shape != theirs.shape or ours.dtype != theirs.dtype:
        return False
    if not theirs.is_floating_point() or (case.rtol == 0 and case.atol == 0):
        return torch.equal(ours, theirs)
    scale = theirs.abs().max().item() if theirs.numel() else 0.0
    return bool(((ours - theirs).abs() <= case.atol * scale + case.rtol * theirs.abs()).all())


def test_every_core_op_is_registered():
    assert {"hashgrid_encode", "sigmoid_mlp", "barycentrics", "interpolate", "vertex_normals", "lambertian_shading",
            "silhouette_pairs", "upsample_background", "composite", "rasterize"} <= set(OPS)


@needs_numba
@pytest.mark.parametrize("op", OPS)
def test_the_cpu_kernel_matches_its_torch_reference_in_values_and_gradients(op):
    entry = kernels.kernel(op)
    assert entry.cpu is not None
    case = entry.case()
    assert kernels.implementation(op, *case.args) is entry.cpu, f"{op}: the kernel does not serve its own case"
    ours = _run(entry, case, entry.cpu)
    with kernels.torch_formulations():  # ops the reference calls run their references too
        assert kernels.implementation(op, *case.args) is entry.reference
        theirs = _run(entry, case, entry.reference)
    assert len(ours) == len(theirs)
    assert any(t.numel() for t in theirs), f"{op}: an empty case compares nothing"
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert _close(a, b, case), f"{op}: output/gradient {k} differs beyond rtol={case.rtol}, atol={case.atol}"


@needs_numba
@pytest.mark.parametrize("op", [op for op in OPS if kernels.kernel(op).case().thread_identical])
def test_the_cpu_kernel_gives_the_same_bits_with_one_and_two_threads(op):
    entry = kernels.kernel(op)
    before = torch.get_num_threads()
    results = []
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            case = entry.case()
            results.append(_run(entry, case, entry.cpu))
    finally:
        torch.set_num_threads(before)
    for k, (one, two) in enumerate(zip(*results)):
        assert torch.equal(one, two), f"{op}: output/gradient {k} depends on the thread count"


def _on(device: str, value):
    """A case argument on ``device``: tensors as leaves again (keeping requires_grad), modules moved."""
    if isinstance(value, torch.Tensor):
        return value.detach().to(device).requires_grad_(value.requires_grad)
    if isinstance(value, torch.nn.Module):
        return value.to(device)
    return value


@pytest.mark.gpu
@pytest.mark.skipif(not (torch.cuda.is_available() and kernels.available("cuda")), reason="needs CUDA and triton")
@pytest.mark.parametrize("op", [op for op in OPS if kernels.kernel(op).cuda is not None])
def test_the_cuda_kernel_matches_its_torch_reference_in_values_and_gradients(op):
    entry = kernels.kernel(op)
    built = entry.case()
    case = kernels.KernelCase(args=tuple(_on("cuda", a) for a in built.args), grad=built.grad,
                              parameters=built.parameters, rtol=built.rtol, atol=built.atol, outputs=built.outputs)
    assert kernels.implementation(op, *case.args) is entry.cuda
    ours = _run(entry, case, entry.cuda)
    with kernels.torch_formulations():
        theirs = _run(entry, case, entry.reference)
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert _close(a, b, case), f"{op}: output/gradient {k} differs beyond rtol={case.rtol}, atol={case.atol}"
