"""Ctrl-C during a run: finish the current step, checkpoint, then stop with ``KeyboardInterrupt``.

A ``KeyboardInterrupt`` raised in the middle of a step (say inside ``optimizer.step()``) would
leave the state half-updated and the checkpoint could not continue bit-identically. So while a
run is optimising, the first SIGINT only sets a flag that the loop reads between steps; a second
SIGINT stops at once (the last periodic checkpoint stays valid). Outside the main thread Python
delivers no signals, and the handler is simply not installed.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

__all__ = ["DeferredInterrupt"]


class DeferredInterrupt:
    """Context manager; ``requested`` turns True after the first Ctrl-C."""

    def __init__(self, on_first=None) -> None:
        self.requested = False
        self._on_first = on_first
        self._previous = None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        if self._on_first is not None:
            self._on_first()

    def __enter__(self) -> "DeferredInterrupt":
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
