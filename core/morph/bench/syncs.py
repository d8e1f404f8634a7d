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
from dataclasses import dataclass, field
from typing import Iterator

import torch
from torch.utils._python_dispatch import TorchDispatchMode

__all__ = ["SyncCount", "count_syncs"]

#: operators that read a tensor's value on the host or size their output by its data
_DATA_DEPENDENT = {"_local_scalar_dense", "nonzero", "nonzero_static", "masked_select", "unique",
                   "_unique", "_unique2", "unique_dim", "unique_consecutive", "repeat_interleave",
                   "bincount", "histc", "_assert_async", "equal", "is_nonzero"}


@dataclass
class SyncCount:
    """What ran: ``events`` (operator or method names, in order) and ``where`` (the caller's line)."""

    events: list[str] = field(default_factory=list)
    where: list[str] = field(default_factory=list)

    @property
    def total(self) -> int:
        return len(self.events)

    def add(self, name: str) -> None:
        self.events.append(name)
        frames = [f for f in traceback.extract_stack()[:-3] if "/torch/" not in f.filename
                  and not f.filename.endswith("syncs.py")]
        self.where.append(f"{frames[-1].filename}:{frames[-1].lineno}" if frames else "?")


class _Counter(TorchDispatchMode):
    def __init__(self, count: SyncCount) -> None:
        super().__init__()
        self.count = count
        self.depth = 0  # conversions counted at the Python level are not counted again here

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func.overloadpacket.__name__
        if self.depth == 0:
            if name in _DATA_DEPENDENT:
                self.count.add(name)
            elif name == "index" and any(isinstance(i, torch.Tensor) and i.dtype == torch.bool
                                         for i in (args[1] if len(args) > 1 else []) if i is not None):
                self.count.add("index[bool]")
            elif name in ("_to_copy", "copy_") and _to_host(func, args, kwargs or {}):
                self.count.add(f"{name} to host")
        return func(*args, **(kwargs or {}))


def _to_host(func, args, kwargs) -> bool:
    """A copy whose source is on an accelerator and whose target is the CPU (never on a CPU-only run)."""
    source = args[1] if func.overloadpacket.__name__ == "copy_" else args[0]
    target = args[0].device if func.overloadpacket.__name__ == "copy_" else kwargs.get("device")
    return (isinstance(source, torch.Tensor) and source.device.type != "cpu" and target is not None
            and torch.device(target).type == "cpu")


@contextlib.contextmanager
def count_syncs() -> Iterator[SyncCount]:
    """Count host synchronisation points of the code run inside (see the module docstring)."""
    count = SyncCount()
    mode = _Counter(count)
    patched = {}

    def wrap(name):
        original = getattr(torch.Tensor, name)

        def counted(self, *args, **kwargs):
            count.add(name)
            mode.depth += 1
            try:
                return original(self, *args, **kwargs)
            finally:
                mode.depth -= 1
        patched[name] = original
        setattr(torch.Tensor, name, counted)

    for name in ("tolist", "numpy", "item", "__bool__", "__float__", "__int__", "__index__"):
        wrap(name)
    try:
        with mode:
            yield count
    finally:
        for name, original in patched.items():
            setattr(torch.Tensor, name, original)
