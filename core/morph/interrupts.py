"""Ctrl-C for every long command: the first stops at the next safe point, the second stops at once.

One mechanism for ``morph run``, ``batch``, ``eval`` and ``animate`` (and whatever calls them)::

    with handling():                            # the CLI's main: one SIGINT handler for the whole command
        with stop_point(notice, kept) as scope:  # a long stage (the steps of a run, the rows of a batch)
            while work:
                scope.check()                   # raises ``Interrupted`` after a first Ctrl-C
                ...

* The **first** Ctrl-C inside a stop point only records the request and prints ``notice`` (for
  example "stopping after this step (Ctrl-C again to stop now)…"); the stage stops where it can
  keep its work (a run checkpoints after the step in progress, a batch after the row in progress).
  A ``KeyboardInterrupt`` raised in the middle of C++ code (torch's zip writer, a renderer) can
  come out as another exception type that a ``except Exception`` around a row would swallow, so
  nothing inside a stop point is ever interrupted by an exception from the handler.
* The **second** Ctrl-C stops the process at once: the temporary files and folders of the writes
  in progress (:func:`undo_on_stop`: ``morph.atomic`` and ``morph.owned_folder`` register theirs)
  are removed, so every output is either its old complete version or its new complete one; the
  innermost stop point's ``kept()`` line (what was kept, how to resume) is printed and the process
  exits with status 130 without unwinding (no traceback, no ``finally`` that might write more).
* Outside a stop point the first Ctrl-C raises ``KeyboardInterrupt`` as Python's own handler does
  (the CLI prints "interrupted", exit 130); a second one while that unwinds stops at once too.

Python runs signal handlers in the main thread only; elsewhere (a Ray worker's thread, a test's
thread) :func:`handling` installs nothing and a stop point only reads the flag.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from types import FrameType
from typing import Callable, Iterator

__all__ = ["Interrupted", "handling", "stop_point", "StopPoint", "undo_on_stop", "requested", "interrupt_behind",
           "raise_if_interrupt", "quiet_until_exit", "EXIT_CODE"]


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped a long command at a safe point (this module); the message is the one
    line the CLI prints (what was kept, how to resume) before it exits with status 130. A
    ``KeyboardInterrupt``, not a ``MorphError`` (so not in ``morph.errors``), so that no
    ``except Exception`` (a batch row's, a retry loop's) can take it for a failure."""

    def __init__(self, message: str = "interrupted") -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


#: the exit status of a command stopped by Ctrl-C (128 + SIGINT, as a shell reports it)
EXIT_CODE = 130


class StopPoint:
    """A stage that stops at its next safe point after a first Ctrl-C; see the module docstring.

    ``notice()``: prints what the first Ctrl-C does; ``kept()``: the one line a second Ctrl-C
    prints (what is kept, how to resume), evaluated at that moment.
    """

    def __init__(self, notice: Callable[[], None] | None = None, kept: Callable[[], str] | None = None) -> None:
        self.notice, self.kept = notice, kept

    @property
    def requested(self) -> bool:
        """Whether Ctrl-C was pressed (in this stage or before it)."""
        return _state.requested

    def check(self, message: str = "interrupted") -> None:
        """Raise ``Interrupted(message)`` if Ctrl-C was pressed."""
        if _state.requested:
            raise Interrupted(message)


class _State:
    def __init__(self) -> None:
        self.requested = False
        self.points: list[StopPoint] = []
        self.undo: dict[int, Callable[[], None]] = {}
        self.installed = False
        #: the line of the stop point an ``Interrupted`` last left, while it unwinds to the CLI's main
        self.leaving: str | None = None


_state = _State()


def requested() -> bool:
    """Whether Ctrl-C was pressed since :func:`handling` began."""
    return _state.requested


def interrupt_behind(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` in ``exc``'s chain (``exc`` itself, its cause or context), or None.

    C++ code (torch, pxr) may turn a ``KeyboardInterrupt`` raised inside it into its own error
    type, and Typer turns one into ``SystemExit(130)``: the interrupt is then behind it.
    """
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def raise_if_interrupt(exc: BaseException) -> None:
    """Raise ``Interrupted`` if ``exc`` is, or hides, a Ctrl-C: never count one as a row's failure."""
    interrupt = interrupt_behind(exc)
    if interrupt is not None:
        raise (interrupt if isinstance(interrupt, Interrupted) else Interrupted()) from exc


def _write_line(text: str) -> None:
    for stream in (sys.stdout, sys.stderr):  # what was printed before stays in order before the line
        with contextlib.suppress(Exception):
            stream.flush()
    cursor = "\x1b[?25h" if os.isatty(2) else ""  # a live progress bar hides the cursor; give it back
    with contextlib.suppress(OSError):
        os.write(2, f"{cursor}\n{text}\n".encode("utf-8", "replace"))


def _stop_now() -> None:
    """The second Ctrl-C: undo the writes in progress, say what is kept, exit 130 at once."""
    for undo in reversed(list(_state.undo.values())):
        with contextlib.suppress(Exception):
            undo()
    line = "stopped at once; the writes in progress were undone (every file is as it was before them)"
    for point in reversed(_state.points):
        if point.kept is not None:
            with contextlib.suppress(Exception):
                line = point.kept()
            break
    else:  # between a stop point and the CLI's main, its ``Interrupted`` carries the line: say it now
        line = _state.leaving or line
    _write_line(line)
    os._exit(EXIT_CODE)


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    if _state.requested:
        _stop_now()
    _state.requested = True
    if not _state.points:
        raise KeyboardInterrupt
    notice = _state.points[-1].notice
    if notice is not None:
        with contextlib.suppress(Exception):
            notice()


def _exit_quietly(signum: int, frame: FrameType | None) -> None:
    for stream in (sys.stdout, sys.stderr):  # what the command printed still reaches its pipe
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(EXIT_CODE)


def quiet_until_exit() -> None:
    """From now on a Ctrl-C ends the process at once with status 130 and prints nothing.

    For the CLI's last moments: after the command returned (or stopped at a safe point) the
    interpreter still runs its finalizers (torch's operator libraries, for one) for up to a second;
    a Ctrl-C pressed then (the second press of an impatient user) would otherwise print a
    ``KeyboardInterrupt`` traceback from inside a ``weakref`` finalizer. Main thread only.
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _exit_quietly)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Install the Ctrl-C handler for the block (main thread only; nested calls are no-ops)."""
    if _state.installed or threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    _state.installed, _state.requested, _state.leaving = True, False, None
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _state.installed, _state.requested, _state.leaving = False, False, None


@contextlib.contextmanager
def stop_point(notice: Callable[[], None] | None = None, kept: Callable[[], str] | None = None
               ) -> Iterator[StopPoint]:
    """A stage that stops at its own safe points after a first Ctrl-C (see :class:`StopPoint`).

    Without :func:`handling` around it (a library call, not the CLI) the handler is installed for
    the stage alone, so that a run called from Python keeps the same two-step Ctrl-C.
    """
    with handling():
        point = StopPoint(notice, kept)
        _state.points.append(point)
        try:
            yield point
        except Interrupted as stopped:
            # a second Ctrl-C while this unwinds (closing files, freeing tensors: long under load)
            # still prints what was kept and how to go on, not a generic line
            _state.leaving = str(stopped)
            raise
        finally:
            _state.points.remove(point)


@contextlib.contextmanager
def undo_on_stop(undo: Callable[[], None]) -> Iterator[None]:
    """Run ``undo()`` (e.g. remove a temporary file) if a second Ctrl-C stops the process in the block."""
    key = id(undo)
    _state.undo[key] = undo
    try:
        yield
    finally:
        _state.undo.pop(key, None)
