"""What the render layer's CPU kernels share: when they serve, how they stand aside, their first
compile, and the finiteness certificates of the gradients they write.

* :func:`numba_serves`: the one dispatch predicate (numba installed, CPU tensors, one float dtype,
  not inside :func:`torch_formulations`); :func:`as_numpy` reads a tensor's memory for a kernel.
* :func:`torch_formulations`: every CPU kernel stands aside inside the block, so the CPU runs the
  torch formulations a GPU runs (the tests compare the two; ``morph bench run`` counts a GPU
  step's syncs this way).
* :func:`uncached_kernels`: numba compiles a kernel on its first call and caches the machine code
  next to its module (``__pycache__``, or numba's user cache where that is read-only), so only the
  first run after an install or an upgrade pays for it: about a second per kernel, some 25 s for a
  first CPU step. The engine says so before that step rather than leaving a silent stall.
* :func:`certify_finite` / :func:`certified_finite`: a kernel that knows whether the gradient it
  wrote is finite says so, and the step's finiteness check need not read it again.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import weakref
from importlib.util import find_spec
from typing import Iterator

import numpy as np
import torch

__all__ = ["KERNEL_MODULES", "uncached_kernels", "numba_serves", "as_numpy", "cpu_kernels_enabled",
           "torch_formulations", "certify_finite", "certified_finite"]

_torch_only = False
_NUMBA = find_spec("numba") is not None

#: the core's modules of numba kernels (a renderer plugin's own kernels are its business)
KERNEL_MODULES = ("morph.render.hashgrid_cpu", "morph.render.antialias_cpu", "morph.render.fragments_cpu",
                  "morph.render.shading_cpu", "morph.render.upsample_cpu", "morph.render.compose_cpu",
                  "morph.render.mlp_cpu")


def uncached_kernels(modules: tuple[str, ...] = KERNEL_MODULES) -> list[str] | None:
    """``module.function`` of each kernel with no cache index on disk; None when numba is missing or
    its cache layout is not the one known here (then nothing can be said)."""
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:
        return None
    missing: list[str] = []
    for name in modules:
        module = importlib.import_module(name)
        for attribute, value in vars(module).items():
            if not isinstance(value, CPUDispatcher) or value.targetoptions.get("inline") == "always":
                continue  # inlined helpers are compiled into their callers, never on their own
            try:
                index = value._cache._cache_file._index_path  # numba's FunctionCache (private layout)
            except AttributeError:
                return None
            if not os.path.exists(index):
                missing.append(f"{name.rsplit('.', 1)[-1]}.{attribute}")
    return missing


def cpu_kernels_enabled() -> bool:
    """False inside :func:`torch_formulations`: every CPU kernel then stands aside."""
    return not _torch_only


@contextlib.contextmanager
def torch_formulations() -> Iterator[None]:
    """Run the render layer's torch formulations (CUDA's code path) on the CPU too, inside the block.

    The hash grid keeps its own backend choice (``HashGridEncoding.backend``): on CUDA it runs
    Triton, not the torch formulation, and its numba kernel reads nothing a GPU would wait for.

    For what only that path shows on a CPU: ``morph bench run`` counts the host syncs a GPU step
    would have this way, and the tests compare each kernel with its formulation.
    """
    global _torch_only
    before, _torch_only = _torch_only, True
    try:
        yield
    finally:
        _torch_only = before


def numba_serves(*tensors: torch.Tensor, float32_only: bool = False) -> bool:
    """True when the CPU kernels serve these tensors: numba installed, kernels enabled (see
    :func:`torch_formulations`), all on the CPU, one dtype, float32 or float64 (numba compiles one
    version of a kernel per dtype; ``float32_only`` for kernels written for float32 alone)."""
    allowed = (torch.float32,) if float32_only else (torch.float32, torch.float64)
    return (_NUMBA and not _torch_only and all(t.device.type == "cpu" for t in tensors)
            and tensors[0].dtype in allowed and all(t.dtype == tensors[0].dtype for t in tensors))


def as_numpy(tensor: torch.Tensor) -> np.ndarray:
    """A CPU tensor's data as a contiguous numpy array (shared memory where it already is contiguous)."""
    return tensor.detach().contiguous().numpy()


# Gradients whose finiteness a kernel established while writing them: data pointer -> (shape,
# version, a weak reference to the array that owns the memory, finite). Few entries (one per
# kernel-written gradient buffer in use).
_certificates: dict[int, tuple] = {}
_MAX_CERTIFICATES = 16


def certify_finite(tensor: torch.Tensor, owner: np.ndarray, finite: bool) -> None:
    """Record that a kernel just wrote ``tensor`` (a CPU gradient made from the numpy array
    ``owner``'s memory) and whether every entry is finite.

    Why: the step's finiteness check (``RunState.finite``) sums every gradient; for the hash
    grid's table that is a second pass over 50 MB, while its backward kernel can say it exactly
    on the way. The record is keyed by the tensor's memory and holds its version counter, so an
    in-place change afterwards (an accumulation into ``.grad``, a clip) voids it, and a weak
    reference to ``owner``, so it dies with the memory (a later tensor at the same address is
    not covered).
    """
    if len(_certificates) >= _MAX_CERTIFICATES:
        _certificates.clear()
    base = owner if owner.base is None else owner.base
    _certificates[tensor.data_ptr()] = (tuple(tensor.shape), tensor._version, weakref.ref(base), bool(finite))


def certified_finite(tensor: torch.Tensor) -> bool | None:
    """Whether every entry of ``tensor`` is finite, as certified by the kernel that wrote it; None
    when no certificate covers the tensor as it is now (then the caller checks it itself)."""
    if tensor.device.type != "cpu" or tensor.is_sparse:
        return None
    record = _certificates.get(tensor.data_ptr())
    if record is None or record[0] != tuple(tensor.shape) or record[1] != tensor._version or record[2]() is None:
        return None
    return record[3]
