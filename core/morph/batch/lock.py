"""One driver per OUT_DIR: an exclusive ``flock`` on ``OUT_DIR/.batch.lock``.

Two drivers on the same folder would run rows twice and interleave the index. The operating
system releases the lock when the holding process dies, however it dies, so a killed driver
never leaves a lock behind and a re-run can start at once. (``flock`` works on local
filesystems and on NFSv4; on filesystems without it the lock is advisory only.)
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import socket
from pathlib import Path
from typing import Iterator

from ..errors import OutputExistsError

__all__ = ["LOCK_NAME", "batch_lock"]

LOCK_NAME = ".batch.lock"


@contextlib.contextmanager
def batch_lock(out_dir: str | Path) -> Iterator[Path]:
    """Hold the lock of ``out_dir`` (created if needed) for the duration of the block."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_NAME
    handle = open(path, "a+")
    try:
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            raise OutputExistsError(
                f"another morph batch is writing to {out_dir} ({holder}); wait for it to finish "
                f"or choose another -o") from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        handle.flush()
        yield path
    finally:
        handle.close()
