"""The kernel registry: op -> (torch reference, CPU kernel, CUDA kernel, availability), and the
one function every call site asks which of them runs.

An *op* is one differentiable (or not) step of the render path that has a torch formulation —
the reference, which CUDA runs unless a CUDA kernel is registered — and compiled kernels that
compute the same thing faster: numba loops on the CPU, Triton on CUDA. The call site of an op
(``morph.render.shading.lambertian``, the ``torch`` renderer's ``rasterize``, …) registers it
once with :func:`register` and calls :func:`implementation` (or :func:`dispatch`) with the op's
arguments; nothing else decides which code runs.

Which one runs: the reference inside :func:`torch_formulations` (or under ``run.kernels:
reference``, see :func:`kernel_selection`); else the compiled kernel of the arguments' device
when one is registered, its compiler is installed (:func:`available`), the arguments have one of
its dtypes and its ``serves`` predicate accepts them; else the reference.

A registration must name its equivalence test case (``case``: a builder of the op's inputs and
the tolerances it is held to): ``tests/kernels/test_equivalence.py`` is generated from the
registry, so a kernel cannot be registered without being compared with its reference.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from importlib.util import find_spec
from typing import Any, Callable, Iterator

import numpy as np
import torch

from ..errors import ConfigError, KernelRegistrationError

__all__ = ["Kernel", "KernelCase", "register", "registered", "kernel", "implementation", "dispatch",
           "resolve", "available", "torch_formulations", "kernel_selection", "check_selection", "reference_only", "same_float",
           "as_numpy", "SELECTIONS", "CHOICES"]

#: values of ``run.kernels``: "auto" (the compiled kernels where they serve) or "reference" (torch everywhere)
SELECTIONS = ("auto", "reference")
#: what a call site may ask for: "auto", or one implementation by name
CHOICES = ("auto", "reference", "cpu", "cuda")

_NUMBA = find_spec("numba") is not None
#: whether triton is installed, looked up once (``find_spec`` reads the file system: 45-90 µs a call)
_TRITON: bool | None = None
_reference_only = False
_registry: dict[str, "Kernel"] = {}


@dataclass(frozen=True)
class KernelCase:
    """The inputs an equivalence test runs an op on, and what it holds the kernel to.

    ``args``: the op's positional arguments (CPU tensors). ``grad``: indices of the arguments
    whose gradients are compared (each must require grad); ``parameters``: further leaves whose
    gradients are compared (a module's weights). ``outputs(result)``: the tensors of the op's
    result to compare (default: the result itself, or its tensors if a tuple). Values and
    gradients agree when ``|kernel − reference| <= atol · max|reference| + rtol · |reference|``
    (0, 0: bit-identical). ``thread_identical``: the CPU kernel claims the same bits with 1 and
    2 threads.
    """

    args: tuple
    grad: tuple[int, ...] = ()
    parameters: tuple[torch.Tensor, ...] = ()
    rtol: float = 1e-5
    atol: float = 1e-6
    thread_identical: bool = False
    outputs: Callable[[Any], tuple[torch.Tensor, ...]] | None = None

    def tensors(self, result: Any) -> tuple[torch.Tensor, ...]:
        if self.outputs is not None:
            return tuple(self.outputs(result))
        if isinstance(result, torch.Tensor):
            return (result,)
        return tuple(value for value in result if isinstance(value, torch.Tensor))


@dataclass(frozen=True)
class Kernel:
    """One op: its torch ``reference`` and the compiled kernels that replace it.

    ``cpu``, ``cuda``: callables with the reference's signature (None: none for that device).
    ``dtypes``: the float dtypes the compiled kernels take (numba compiles one version per dtype).
    ``serves(*args)``: what else the arguments need (their tensors on one device and of one
    dtype, no gradient where the kernel has none, ...); the registry checks the device and dtype.
    ``cuda_serves()``: a run-time condition of the CUDA kernel (e.g. not under torch's
    deterministic algorithms: atomic adds are not deterministic).
    ``case``: the builder of its equivalence test case (:class:`KernelCase`); required.
    ``modules``: the modules holding the compiled code (the first run's compile notice, the
    sync counter's CPU-only code). ``sync_places``: where the reference may wait for the
    device, as "function operator" (``morph.bench.syncs``), for ops whose syncs depend on the data.
    """

    op: str
    reference: Callable[..., Any]
    case: Callable[[], KernelCase] | None
    cpu: Callable[..., Any] | None = None
    cuda: Callable[..., Any] | None = None
    dtypes: tuple[torch.dtype, ...] = (torch.float32, torch.float64)
    serves: Callable[..., bool] = lambda *args: True
    cuda_serves: Callable[[], bool] = lambda: True
    modules: tuple[str, ...] = ()
    sync_places: frozenset[str] = field(default_factory=frozenset)


def register(entry: Kernel) -> Kernel:
    """Add ``entry`` to the registry (again: replaces it, as a reloaded module does).

    Raises KernelRegistrationError when it has compiled kernels but no equivalence test case.
    """
    if entry.case is None and (entry.cpu is not None or entry.cuda is not None):
        raise KernelRegistrationError(
            f"kernel {entry.op!r} has no equivalence test case: pass case=<a builder of its KernelCase>, "
            "which tests/kernels/test_equivalence.py runs against the torch reference")
    _registry[entry.op] = entry
    return entry


def registered() -> dict[str, Kernel]:
    """Every registered op, the core's included (their call-site modules are imported here)."""
    import importlib

    for module in _CORE_CALL_SITES:
        importlib.import_module(module)
    return dict(_registry)


def kernel(op: str) -> Kernel:
    """The registration of ``op``; ConfigError naming the registered ones when there is none."""
    try:
        return _registry[op]
    except KeyError:
        raise ConfigError(f"no kernel op {op!r} is registered (registered: {', '.join(sorted(_registry))}); "
                          "register it with morph.kernels.register, or import the plugin that does") from None


def available(device: torch.device | str) -> bool:
    """True when the compiler of the kernels for ``device``'s type is installed: numba for the
    CPU, triton for CUDA (neither is imported here: that takes a while and needs no GPU)."""
    kind = torch.device(device).type
    if kind == "cpu":
        return _NUMBA
    if kind == "cuda":
        global _TRITON
        if _TRITON is None:
            _TRITON = find_spec("triton") is not None
        return _TRITON
    return False


def reference_only() -> bool:
    """True inside :func:`torch_formulations` (or ``run.kernels: reference``): every op runs its reference."""
    return _reference_only


def resolve(op: str, device: torch.device | str, dtype: torch.dtype, choice: str = "auto") -> str:
    """Which implementation of ``op`` runs on ``device`` for ``dtype``: "cpu", "cuda" or "reference".

    ``choice`` "auto" decides as the module docstring says; "reference", "cpu" or "cuda" asks
    for one (the caller has checked that it can run there: e.g. Triton's interpreter runs a
    "cuda" kernel on CPU tensors) and raises ConfigError when it is not registered or its
    compiler is missing.
    """
    entry = kernel(op)
    if choice not in CHOICES:
        raise ConfigError(f"kernel choice {choice!r} for {op!r}: use {', '.join(CHOICES)}")
    if choice == "reference":
        return "reference"
    if choice != "auto":
        if getattr(entry, choice) is None or not available(choice):
            needs = "numba (pip install numba)" if choice == "cpu" else "triton"
            raise ConfigError(f"the {choice} kernel of {op!r} is not available: it needs {needs}; "
                              "use the automatic choice")
        return choice
    kind = torch.device(device).type
    if _reference_only or kind not in ("cpu", "cuda") or dtype not in entry.dtypes:
        return "reference"
    if getattr(entry, kind) is None or not available(kind) or (kind == "cuda" and not entry.cuda_serves()):
        return "reference"
    return kind


def implementation(op: str, *args: Any, choice: str = "auto") -> Callable[..., Any]:
    """The callable that runs ``op`` on these arguments (its reference or a compiled kernel).

    The device and dtype are those of the first floating-point tensor among ``args``; the
    kernel's ``serves`` predicate then sees all of them (``choice`` "auto" only).
    """
    entry = kernel(op)
    probe = next((a for a in args if isinstance(a, torch.Tensor) and a.is_floating_point()), None)
    if probe is None:
        return entry.reference
    path = resolve(op, probe.device, probe.dtype, choice)
    if path == "reference" or (choice == "auto" and not entry.serves(*args)):
        return entry.reference
    return getattr(entry, path)


def dispatch(op: str, *args: Any, choice: str = "auto") -> Any:
    """Run ``op`` on ``args`` with :func:`implementation`'s choice."""
    return implementation(op, *args, choice=choice)(*args)


@contextlib.contextmanager
def torch_formulations() -> Iterator[None]:
    """Run every op's torch reference inside the block, on every device (CUDA's code path on the
    CPU): the compiled kernels stand aside.

    For what only that path shows on a CPU: ``morph bench run`` counts the host syncs a GPU step
    would have this way, and the tests compare each kernel with its reference.
    """
    global _reference_only
    before, _reference_only = _reference_only, True
    try:
        yield
    finally:
        _reference_only = before


@contextlib.contextmanager
def kernel_selection(selection: str) -> Iterator[None]:
    """``run.kernels`` for the block: "auto" leaves the choice to :func:`resolve`, "reference" is
    :func:`torch_formulations`."""
    check_selection(selection)
    with torch_formulations() if selection == "reference" else contextlib.nullcontext():
        yield


def check_selection(selection: str) -> None:
    """ConfigError unless ``selection`` is a value of ``run.kernels``."""
    if selection not in SELECTIONS:
        raise ConfigError(f"run.kernels={selection!r}: use auto (compiled kernels where they serve) "
                          "or reference (the torch formulations everywhere)")


def same_float(*tensors: torch.Tensor) -> bool:
    """True when ``tensors`` are on one device with one dtype (a compiled kernel's usual need)."""
    first = tensors[0]
    return all(t.device == first.device and t.dtype == first.dtype for t in tensors)


def as_numpy(tensor: torch.Tensor) -> np.ndarray:
    """A CPU tensor's data as a contiguous numpy array (shared memory where it already is contiguous)."""
    return tensor.detach().contiguous().numpy()


#: the core's modules that register an op (imported by :func:`registered`); a plugin registers
#: its own when it is imported
_CORE_CALL_SITES = ("morph.render.hashgrid", "morph.render.field", "morph.render.barycentrics",
                    "morph.render.interpolate", "morph.render.shading", "morph.render.antialias",
                    "morph.render.pipeline")
