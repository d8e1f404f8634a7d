"""Count the points where a computation waits for the device, on any device (CPU included).

On CUDA every conversion of a tensor to a Python value (``item``, ``bool``, ``float``, ``int``,
``tolist``, ``numpy``), every copy to the host and every operator whose output shape depends on
the data (``nonzero``, boolean-mask indexing, ``unique``, …) blocks the host until the GPU has
caught up. ``torch.cuda.set_sync_debug_mode`` reports these only on CUDA; :func:`count_syncs`
counts the same events through torch's dispatcher, so a CPU test can check that a code path
synchronises at most N times before it ever runs on a GPU.

    with count_syncs() as syncs:
        optimisation_step(session, 0)
    syncs.total, syncs.events   # e.g. 1, ["tolist"]
"""

from __future__ import annotations

import contextlib
import traceback
from pathlib import Path
from dataclasses import dataclass, field
from typing import Iterator

import torch
from torch.utils._python_dispatch import TorchDispatchMode

__all__ = ["SyncEvent", "SyncCount", "count_syncs", "HOST_SIDE", "RENDER_LAYER", "RENDER_LAYER_SYNCS",
           "kernel_sync_places", "cpu_kernel_files", "cpu_only", "device_syncs"]

#: operators that read a tensor's value on the host or size their output by its data
_DATA_DEPENDENT = {"_local_scalar_dense", "nonzero", "nonzero_static", "masked_select", "unique",
                   "_unique", "_unique2", "unique_dim", "unique_consecutive", "repeat_interleave",
                   "bincount", "histc", "_assert_async", "equal", "is_nonzero"}
#: conversions of a tensor to Python values (each reads the tensor on the host)
_CONVERSIONS = ("tolist", "numpy", "item", "__bool__", "__float__", "__int__", "__index__")
#: functions that draw a step's views from the run's CPU generator (``generators.views``): their
#: tensors are on the CPU whatever the run's device, so their conversions never wait for a GPU
HOST_SIDE = ("sample_cameras", "sample_view_conditions")
#: the render layer's own sync points (functions, for :meth:`SyncCount.outside`): the rasterizer
#: and the screen-space passes size their work by the covered pixels and the silhouette edges
#: (``nonzero``, ``repeat_interleave``); ``normalization`` checks the vertices on the CPU only
RENDER_LAYER = ("rasterize", "barycentrics", "silhouette_pairs", "normalization")
#: every device sync the core's render layer makes in one step, as "function name" → count
#: (:meth:`SyncCount.by_function`), on an accelerator's path (``cameras.CHECKED_ON_HOST`` empty:
#: ``normalization`` reads nothing). Each sizes the work by the data, which a compact list
#: needs; a dense pass would do the downstream work for every pixel or half-edge instead:
#:
#: * ``_barycentrics_reference nonzero``: the covered pixels. Everything after it (interpolation, the
#:   albedo field, shading) runs per fragment; at 256² the body covers about 13 % of the
#:   pixels, so a dense pass would do ~8× the field's work, the largest stage of a CPU step.
#: * ``_silhouette_half_edges nonzero``: the silhouette half-edges (a few % of V·F·3).
#: * ``_crossings repeat_interleave``: one row per pixel-centre line an edge crosses (merging
#:   this with the one above by counting every half-edge's crossings took the pass from 8 to
#:   15 ms on the CPU: see ``render.antialias``).
#: * ``_silhouette_pairs_reference nonzero``: the pairs that pass the depth test; the blend in
#:   ``render.pipeline._compose`` reads the inside pixel's fragment, which only a kept pair has.
#:
#: ``tests/bench/test_syncs.py`` asserts exactly this table, so a new sync fails there.
RENDER_LAYER_SYNCS = {"_barycentrics_reference nonzero": 1, "_silhouette_half_edges nonzero": 1,
                      "_crossings repeat_interleave": 1, "_silhouette_pairs_reference nonzero": 1}


def kernel_sync_places(op: str) -> frozenset[str]:
    """Where ``op``'s reference may sync, as its registration declares ("function operator"; e.g.
    the ``torch`` renderer's ``rasterize``, whose chunks depend on the mesh and the resolution)."""
    from ..kernels import kernel

    return kernel(op).sync_places


def cpu_kernel_files() -> tuple[str, ...]:
    """The file names of the registered ops' compiled CPU kernels (the core's and the imported
    plugins'): CPU tensors only, so their syncs never wait for an accelerator (CUDA runs the
    reference or a Triton kernel)."""
    from ..kernels import kernel_modules

    return tuple(f"{name.rsplit('.', 1)[-1]}.py" for name in kernel_modules())


def cpu_only() -> tuple[str, ...]:
    """Code whose syncs only ever read CPU tensors: the views' draws, the compiled CPU kernels, and
    the vertex checks of ``normalization``, which run on CPU vertices only (``cameras.CHECKED_ON_HOST``)."""
    return (*HOST_SIDE, *cpu_kernel_files(), "check_normalizable")


@dataclass(frozen=True)
class SyncEvent:
    """One sync point: ``kind`` "conversion" or "data-dependent", the method or operator ``name``,
    ``where`` (file:line of the innermost caller outside torch; ``function`` its name) and ``functions`` (its call stack:
    function names and file names)."""

    kind: str
    name: str
    where: str
    functions: tuple[str, ...]
    #: the innermost caller's function name
    function: str = "?"


@dataclass
class SyncCount:
    """The sync points of the code run inside :func:`count_syncs`, in order."""

    events: list[SyncEvent] = field(default_factory=list)

    @property
    def total(self) -> int:
        return len(self.events)

    def outside(self, *functions: str, kind: str | None = None) -> list[SyncEvent]:
        """Events not called from any of ``functions`` (function or file names), optionally of one ``kind``."""
        return [e for e in self.events if not set(functions) & set(e.functions) and kind in (None, e.kind)]

    def summary(self) -> dict[str, int]:
        """{"file:line name": count} — where the syncs are (for a benchmark's JSON)."""
        counts: dict[str, int] = {}
        for event in self.events:
            key = f"{event.where} {event.name}"
            counts[key] = counts.get(key, 0) + 1
        return counts

    def by_function(self, *within: str) -> dict[str, int]:
        """{"function name": count} by the innermost caller's function, for the events called
        from any of ``within`` (function or file names; all events when none is given)."""
        counts: dict[str, int] = {}
        for event in self.events:
            if not within or set(within) & set(event.functions):
                key = f"{event.function} {event.name}"
                counts[key] = counts.get(key, 0) + 1
        return counts

    def add(self, kind: str, name: str) -> None:
        frames = [f for f in traceback.extract_stack()[:-2] if "/torch/" not in f.filename
                  and f.filename != __file__]
        where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "?"
        self.events.append(SyncEvent(kind, name, where, tuple(f.name for f in frames) + tuple(Path(f.filename).name for f in frames),
                                     frames[-1].name if frames else "?"))


class _Counter(TorchDispatchMode):
    def __init__(self, count: SyncCount) -> None:
        super().__init__()
        self.count = count
        self.depth = 0  # inside a counted conversion: its own operators are not counted again

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        name = func.overloadpacket.__name__
        if self.depth == 0:
            if name in _DATA_DEPENDENT:
                self.count.add("data-dependent", name)
            elif name == "index" and len(args) > 1 and any(
                    isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in args[1] if i is not None):
                self.count.add("data-dependent", "index[bool]")
            elif name in ("_to_copy", "copy_") and _to_host(name, args, kwargs):
                self.count.add("conversion", f"{name} to host")
        return func(*args, **kwargs)


def _to_host(name: str, args, kwargs) -> bool:
    """A copy from an accelerator to the CPU (never seen on a CPU-only machine)."""
    source = args[1] if name == "copy_" else args[0]
    target = args[0].device if name == "copy_" else kwargs.get("device")
    return (isinstance(source, torch.Tensor) and source.device.type != "cpu" and target is not None
            and torch.device(target).type == "cpu")


@contextlib.contextmanager
def count_syncs() -> Iterator[SyncCount]:
    """Count host synchronisation points of the code run inside (see the module docstring).

    Not thread-safe: it patches ``torch.Tensor``'s conversion methods for its duration.
    """
    count = SyncCount()
    mode = _Counter(count)
    originals = {name: getattr(torch.Tensor, name) for name in _CONVERSIONS}

    def counted(name, original):
        def method(self, *args, **kwargs):
            if mode.depth == 0:
                count.add("conversion", name)
            mode.depth += 1
            try:
                return original(self, *args, **kwargs)
            finally:
                mode.depth -= 1
        return method

    for name, original in originals.items():
        setattr(torch.Tensor, name, counted(name, original))
    try:
        with mode:
            yield count
    finally:
        for name, original in originals.items():
            setattr(torch.Tensor, name, original)


def device_syncs(count: SyncCount) -> dict:
    """The events of a step counted on the CPU that would wait for an accelerator:
    {"total": n, "by_function": {"function name": count}} (everything but :func:`cpu_only`)."""
    events = SyncCount(count.outside(*cpu_only()))
    return {"total": events.total, "by_function": events.by_function()}
