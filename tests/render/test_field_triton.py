"""The Triton hash-grid kernels against the torch formulation; which implementation runs where.

CI has no GPU, so the kernels run in Triton's interpreter (``TRITON_INTERPRET=1``, CPU tensors).
The variable is read when a kernel is defined, so those checks run in a fresh subprocess.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest
import torch

from morph.errors import ConfigError
from morph import kernels
from morph.render.hashgrid import HashGridEncoding, hashgrid_backend
from morph.render.hashgrid_check import hashgrid_agreement

needs_triton = pytest.mark.skipif(not kernels.available("cuda"), reason="triton is not installed (pip install triton)")

# Runs in the subprocess: features and both gradients of the Triton path and the torch path on
# the same table and points, for a grid with dense and hashed levels, and max errors as JSON.
_COMPARE = textwrap.dedent("""
    import json, sys
    import torch
    from morph.render.hashgrid import HashGridEncoding

    def compare(features, want_points, count):
        reference = HashGridEncoding(levels=5, features_per_level=features, base_resolution=4,
                                     per_level_scale=2.0, log2_table_size=9, backend="torch")
        assert 0 < reference.num_dense < reference.levels  # both index kinds are exercised
        fused = HashGridEncoding(levels=5, features_per_level=features, base_resolution=4,
                                 per_level_scale=2.0, log2_table_size=9, backend="triton")
        torch.nn.init.normal_(reference.table, generator=torch.Generator().manual_seed(0))
        fused.table.data.copy_(reference.table.data)
        points = torch.rand(count, 3, generator=torch.Generator().manual_seed(1))
        assert fused.active_backend(points) == "triton"
        points[:3] = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.25, 1.0]])  # grid edges
        results = []
        for encoding in (reference, fused):
            query = points.clone().requires_grad_(want_points)
            out = encoding(query)
            weights = torch.linspace(-1, 1, out.numel()).reshape(out.shape)
            inputs = [encoding.table] + ([query] if want_points else [])
            results.append([out, *torch.autograd.grad((out * weights).sum(), inputs)])
        return [[(a - b).abs().max().item(), b.abs().max().item()] for a, b in zip(results[1], results[0])]

    empty = HashGridEncoding(levels=3, log2_table_size=8, backend="triton")(torch.zeros(0, 3, requires_grad=True))
    empty.sum().backward()
    print(json.dumps({"f2_points": compare(2, True, 300), "f3_table_only": compare(3, False, 70),
                      "empty_shape": list(empty.shape)}))
""")


@pytest.fixture(scope="module")
def interpreted_errors():
    env = {**os.environ, "TRITON_INTERPRET": "1"}
    done = subprocess.run([sys.executable, "-c", _COMPARE], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@needs_triton
@pytest.mark.slow
def test_triton_kernels_match_torch_ops_in_values_and_gradients(interpreted_errors):
    # same float32 arithmetic and hash; sums in another order: differences at float rounding
    names = ("features", "table gradient", "point gradient")
    for case in ("f2_points", "f3_table_only"):
        for (error, scale), name in zip(interpreted_errors[case], names):
            assert error <= 1e-5 * max(scale, 1.0), (case, name, error, scale)
    assert interpreted_errors["empty_shape"] == [0, 6]


def test_auto_picks_numba_on_the_cpu_and_triton_on_cuda_unless_deterministic(monkeypatch):
    assert hashgrid_backend("cpu") == ("numba" if kernels.available("cpu") else "torch")
    assert hashgrid_backend("cpu", torch.float64) == "torch"
    assert hashgrid_backend("cuda") == ("triton" if kernels.available("cuda") else "torch")
    assert hashgrid_backend("cuda", backend="torch") == "torch"
    # a deterministic run (run.deterministic) keeps torch's index_add_: atomic adds land in any order
    # (the flag is faked: switching torch's mode on costs seconds on first use)
    monkeypatch.setattr(torch, "are_deterministic_algorithms_enabled", lambda: True)
    assert hashgrid_backend("cuda") == "torch"


@needs_triton
def test_triton_backend_refuses_where_it_cannot_run(monkeypatch):
    monkeypatch.delenv("TRITON_INTERPRET", raising=False)
    with pytest.raises(ConfigError, match="backend 'triton' runs float32 on CUDA"):
        HashGridEncoding(levels=2, log2_table_size=8, backend="triton")(torch.rand(4, 3))


@pytest.mark.gpu
@pytest.mark.skipif(not (torch.cuda.is_available() and kernels.available("cuda")), reason="needs CUDA and triton")
def test_triton_kernels_match_torch_ops_on_cuda():
    reference = HashGridEncoding(levels=16, log2_table_size=14, backend="torch").cuda()
    fused = HashGridEncoding(levels=16, log2_table_size=14, backend="triton").cuda()
    torch.nn.init.normal_(reference.table)
    fused.table.data.copy_(reference.table.data)
    points = torch.rand(20000, 3, device="cuda")
    results = []
    for encoding in (reference, fused):
        query = points.clone().requires_grad_(True)
        out = encoding(query)
        results.append([out, *torch.autograd.grad(out.square().sum(), [encoding.table, query])])
    for ours, theirs in zip(results[1], results[0]):
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-4 * theirs.abs().max().item())


def test_the_agreement_check_compares_the_kernel_of_this_device_with_torch_ops():
    report = hashgrid_agreement("cpu", points=3000, log2_table_size=12)
    if not kernels.available("cpu"):
        assert report["backend"] == "torch" and report["agree"] is None
        return
    assert report["backend"] == "numba" and report["agree"] is True
    assert 0 <= report["point_gradient"] < 1e-4 and report["features"] < 1e-6
