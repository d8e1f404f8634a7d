"""The fields' MLP with its compiled CPU backward against the torch formulation ``sigmoid(mlp(x))``."""

from __future__ import annotations

import pytest
import torch

from morph import kernels
from morph.kernels import sigmoid_mlp as mlp_cpu
from morph.kernels import torch_formulations
from morph.render.config import FieldConfig
from morph.render.field import AlbedoField, BackgroundField, sigmoid_mlp

needs_numba = pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")


def _mlp(inputs: int, seed: int = 0) -> torch.nn.Sequential:
    torch.manual_seed(seed)
    return torch.nn.Sequential(torch.nn.Linear(inputs, 64), torch.nn.ReLU(inplace=True), torch.nn.Linear(64, 3))


def _values_and_gradients(mlp, x, weights, reference: bool):
    inputs = [x, *mlp.parameters()] if x.requires_grad else list(mlp.parameters())
    if reference:
        with torch_formulations():
            out = sigmoid_mlp(mlp, x)
    else:
        out = sigmoid_mlp(mlp, x)
    return [out.detach(), *torch.autograd.grad((out * weights).sum(), inputs)]


@needs_numba
@pytest.mark.parametrize("inputs, points, input_gradient", [(32, 5000, True), (9, 3000, False), (4, 7, True)])
def test_compiled_backward_matches_autograd_of_the_torch_formulation(inputs, points, input_gradient):
    # the albedo MLP (32 hash-grid features, gradient to the points), the background's (9 SH
    # coefficients, no input gradient) and fewer points than one chunk
    mlp = _mlp(inputs)
    generator = torch.Generator().manual_seed(1)
    x = (torch.randn(points, inputs, generator=generator) * 2).requires_grad_(input_gradient)
    weights = torch.randn(points, 3, generator=generator)
    ours = _values_and_gradients(mlp, x, weights, reference=False)
    theirs = _values_and_gradients(mlp, x, weights, reference=True)
    names = ["output", *(["d x"] if input_gradient else []), "d W1", "d b1", "d W2", "d b2"]
    assert len(ours) == len(theirs) == len(names)
    for a, b, name in zip(ours, theirs, names):
        assert a.shape == b.shape, name
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5 * b.abs().max().item()), name
    hidden = torch.relu(x.detach() @ mlp[0].weight.detach().t() + mlp[0].bias.detach())
    assert (hidden == 0).any() and (hidden > 0).any()  # both sides of the relu are exercised


@needs_numba
def test_compiled_backward_passes_gradcheck_against_finite_differences():
    mlp = _mlp(5)
    # the kernel is float32-only: check the Function itself in float32 against float64 differences
    params = [p.detach().clone().requires_grad_(True) for p in mlp.parameters()]
    xf = torch.randn(40, 5, generator=torch.Generator().manual_seed(2)).requires_grad_(True)

    def through(x32, w1, b1, w2, b2):
        return mlp_cpu._SigmoidMLP.apply(x32, w1, b1, w2, b2, 1)

    out = through(xf, *params)
    weights = torch.randn_like(out)
    grads = torch.autograd.grad((out * weights).sum(), [xf, *params])
    eps = 1e-6  # the differences are taken in float64: small steps do not cross a relu kink
    for tensor, grad in zip([xf, *params], grads):
        flat, numeric = tensor.detach().double().reshape(-1), torch.empty(tensor.numel(), dtype=torch.float64)
        for i in range(tensor.numel()):
            values = []
            for sign in (1, -1):
                probe = flat.clone()
                probe[i] += sign * eps
                args = [probe.reshape(tensor.shape) if t is tensor else t.detach().double() for t in [xf, *params]]
                hidden = torch.relu(args[0] @ args[1].t() + args[2])
                values.append((torch.sigmoid(hidden @ args[3].t() + args[4]) * weights.double()).sum())
            numeric[i] = (values[0] - values[1]) / (2 * eps)
        assert torch.allclose(grad.double().reshape(-1), numeric, rtol=1e-3, atol=1e-5)


@needs_numba
def test_compiled_backward_is_bit_identical_with_any_thread_count():
    mlp = _mlp(32)
    x = torch.randn(3 * mlp_cpu.CHUNK + 17, 32, requires_grad=True)
    weights = torch.randn(x.shape[0], 3)
    results = []
    for threads in (1, 2, 3):
        out = mlp_cpu._SigmoidMLP.apply(x, *mlp.parameters(), threads)
        results.append(torch.autograd.grad((out * weights).sum(), [x, *mlp.parameters()]))
    for other in results[1:]:
        assert all(torch.equal(a, b) for a, b in zip(results[0], other))


@needs_numba
def test_fields_take_the_compiled_path_on_the_cpu_and_the_torch_one_elsewhere():
    calls = []
    original = mlp_cpu._SigmoidMLP.apply

    def counting(*args):
        calls.append(args[0].shape)
        return original(*args)

    albedo, background = AlbedoField(FieldConfig(log2_table_size=12)), BackgroundField(FieldConfig())
    mlp_cpu._SigmoidMLP.apply = counting
    try:
        albedo(torch.rand(10, 3) - 0.5).sum().backward()
        background(torch.randn(10, 3)).sum().backward()
        assert len(calls) == 2
        with torch.no_grad():  # baking: nothing to differentiate
            albedo(torch.rand(10, 3) - 0.5)
        with torch_formulations():
            albedo(torch.rand(10, 3) - 0.5).sum().backward()
        albedo.double()(torch.rand(10, 3, dtype=torch.float64) - 0.5).sum().backward()  # float64: torch
        assert len(calls) == 2
    finally:
        mlp_cpu._SigmoidMLP.apply = original


def test_other_stacks_fall_back_to_the_torch_formulation():
    four_outputs = torch.nn.Sequential(torch.nn.Linear(3, 8), torch.nn.ReLU(), torch.nn.Linear(8, 4))
    x = torch.randn(5, 3, requires_grad=True)
    assert torch.equal(sigmoid_mlp(four_outputs, x), torch.sigmoid(four_outputs(x)))
