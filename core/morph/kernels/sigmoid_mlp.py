"""The fields' MLP, ``sigmoid(W₂ · relu(W₁ x + b₁) + b₂)``, with a hand-written CPU backward (numba).

The two GEMMs that carry the work (``x W₁ᵀ`` forward, ``dW₁`` and ``dx`` backward) stay MKL's; what
is replaced is the rest of autograd's backward, which at 4 × 256² (some 35k albedo points, 64
hidden units, 3 outputs) cost more than those GEMMs: the sigmoid's backward, a 3-column GEMM
for the hidden gradient, ``threshold_backward`` over the [P, 64] activations, a [3, P] × [P, 64]
GEMM for dW₂ and two bias sums (about 9 ms on two cores, ``threshold_backward`` alone 3 ms).
Here one pass over the hidden activations does all of it: per point, the output gradient
through the sigmoid, the hidden gradient (vectorised over the hidden units), and the running
dW₂, db₂ and db₁. ``dW₁`` is computed as ``(xᵀ dh)ᵀ``, the orientation MKL is fast at for a
thin input (the background's 9 SH coefficients: 0.5 ms instead of 2.2 ms).

Deterministic on any thread count: the points are cut into fixed chunks (``CHUNK``, not one
per thread), each chunk accumulates its own partial sums in point order, and the partials add
up in chunk order. The torch formulation (``sigmoid(mlp(x))``, :func:`morph.render.field.sigmoid_mlp`) stays the
reference and the CUDA path (``tests/render/test_mlp.py`` compares values and all five gradients).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..threads import run_parallel
from .registry import as_numpy

try:
    import numba
except ImportError:  # optional: the torch formulation serves without it
    numba = None

__all__ = ["sigmoid_mlp_cpu", "CHUNK"]

#: points per partial sum of the backward (fixed, so that the sums do not depend on the thread count)
CHUNK = 2048

if numba is not None:
    @numba.njit(cache=True, nogil=True)
    def _backward_chunk(hidden, output, grad_output, w2, grad_hidden, grad_w2, grad_b2, grad_b1, start, stop):
        """Points [start, stop): grad_hidden rows, and this chunk's dW₂ [3, H], db₂ [3], db₁ [H] (zeroed here).

        ``hidden`` [P, H] = relu(W₁ x + b₁), ``output`` [P, 3] = the sigmoid's output. Three
        outputs (rgb) written out, so that the loop over the hidden units vectorises (a loop
        over a run-time output count inside it made the kernel 4× slower).
        """
        units = w2.shape[1]
        one = np.float32(1.0)
        grad_w2[:] = 0.0
        grad_b2[:] = 0.0
        grad_b1[:] = 0.0
        for p in range(start, stop):
            y0, y1, y2 = output[p, 0], output[p, 1], output[p, 2]  # through the sigmoid: y (1 − y)
            t0 = grad_output[p, 0] * y0 * (one - y0)
            t1 = grad_output[p, 1] * y1 * (one - y1)
            t2 = grad_output[p, 2] * y2 * (one - y2)
            grad_b2[0] += t0
            grad_b2[1] += t1
            grad_b2[2] += t2
            row, grad_row = hidden[p], grad_hidden[p]
            for h in range(units):
                v = row[h]
                g = t0 * w2[0, h] + t1 * w2[1, h] + t2 * w2[2, h]
                g = g if v > 0 else np.float32(0.0)  # relu's gradient, from its output
                grad_row[h] = g
                grad_b1[h] += g
                grad_w2[0, h] += t0 * v
                grad_w2[1, h] += t1 * v
                grad_w2[2, h] += t2 * v


class _SigmoidMLP(torch.autograd.Function):
    """[P, I] -> [P, 3]: sigmoid(W₂ relu(W₁ x + b₁) + b₂), float32 CPU tensors."""

    @staticmethod
    def forward(ctx, x, w1, b1, w2, b2, threads):
        hidden = torch.addmm(b1, x, w1.t()).clamp_min_(0.0)
        output = torch.addmm(b2, hidden, w2.t()).sigmoid_()
        ctx.save_for_backward(x, w1, w2, hidden, output)
        ctx.threads = threads
        return output

    @staticmethod
    def backward(ctx, grad_output):
        x, w1, w2, hidden, output = ctx.saved_tensors
        count, units = hidden.shape
        chunks = max(1, -(-count // CHUNK))
        hidden_np, output_np, w2_np = as_numpy(hidden), as_numpy(output), as_numpy(w2)
        grad_np = as_numpy(grad_output.to(torch.float32))
        grad_hidden = np.empty((count, units), dtype=np.float32)
        partial_w2 = np.empty((chunks, 3, units), dtype=np.float32)
        partial_b2 = np.empty((chunks, 3), dtype=np.float32)
        partial_b1 = np.empty((chunks, units), dtype=np.float32)
        run_parallel(lambda k: _backward_chunk(hidden_np, output_np, grad_np, w2_np, grad_hidden, partial_w2[k],
                                               partial_b2[k], partial_b1[k], k * CHUNK, min(count, (k + 1) * CHUNK)),
                     list(range(chunks)), ctx.threads)
        grad_hidden_t = torch.from_numpy(grad_hidden)
        grad_x = grad_hidden_t.mm(w1) if ctx.needs_input_grad[0] else None
        grad_w1 = x.t().mm(grad_hidden_t).t().contiguous() if ctx.needs_input_grad[1] else None
        return (grad_x, grad_w1, torch.from_numpy(partial_b1.sum(0)), torch.from_numpy(partial_w2.sum(0)),
                torch.from_numpy(partial_b2.sum(0)), None)


def sigmoid_mlp_cpu(first: nn.Linear, second: nn.Linear, x: torch.Tensor) -> torch.Tensor:
    """``sigmoid(second(relu(first(x))))`` for float32 CPU [P, I] -> [P, 3], with the compiled backward."""
    return _SigmoidMLP.apply(x, first.weight, first.bias, second.weight, second.bias, torch.get_num_threads())
