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

__all__ = ["SyncEvent", "SyncCount", "count_syncs", "HOST_SIDE", "RENDER_LAYER", "FIELD_CPU"]

#: operators that read a tensor's value on the host or size their output by its data
_DATA_DEPENDENT = {"_local_scalar_dense", "nonzero", "nonzero_static", "masked_select", "unique",
                   "_unique", "_unique2", "unique_dim", "unique_consecutive", "repeat_interleave",
                   "bincount", "histc", "_assert_async", "equal", "is_nonzero"}
#: conversions of a tensor to Python values (each reads the tensor on the host)
_CONVERSIONS = ("tolist", "numpy", "item", "__bool__", "__float__", "__int__", "__index__")
#: functions that draw a step's views from the run's CPU generator (``generators.views``): their
#: tensors are on the CPU whatever the run's device, so their conversions never wait for a GPU
HOST_SIDE = ("sample_cameras", "sample_view_conditions")
#: the render layer's own sync points, left for the renderer's owners: the rasterizer and the
#: screen-space passes size their work by the covered pixels (``nonzero``), and ``normalization``
#: checks the vertices (finite, non-zero extent) before it frames them
RENDER_LAYER = ("rasterize", "barycentrics", "silhouette_pairs", "normalization")
#: the hash grid's numba kernel: CPU tensors only (CUDA runs the torch or Triton path)
FIELD_CPU = ("hashgrid_cpu.py",)


@dataclass(frozen=True)
class SyncEvent:
    """One sync point: ``kind`` "conversion" or "data-dependent", the method or operator ``name``,
    ``where`` (file:line of the innermost caller outside torch) and ``functions`` (its call stack:
    function names and file names)."""

    kind: str
    name: str
    where: str
    functions: tuple[str, ...]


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

    def add(self, kind: str, name: str) -> None:
        frames = [f for f in traceback.extract_stack()[:-2] if "/torch/" not in f.filename
                  and f.filename != __file__]
        where = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "?"
        self.events.append(SyncEvent(kind, name, where, tuple(f.name for f in frames) + tuple(Path(f.filename).name for f in frames)))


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
