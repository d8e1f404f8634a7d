"""Running ``morph`` in tests: in this process (as the console script or through typer's runner) or
as a real process (signals, exit codes, stderr), and what such tests compare.

Part of the test kit a plugin's tests use (with :mod:`morph.testing` and its pytest plugin), so
that the in-tree plugins' tests need no file of the repository's ``tests/``::

    from morph_cli.testing import folder_hash, morph, one_line

    def test_refuses_to_overwrite(monkeypatch, tmp_path):
        before = folder_hash(tmp_path)
        assert morph(monkeypatch, "metric", "export-clip", SOURCE, tmp_path) == 1
        assert folder_hash(tmp_path) == before

``python -m morph_cli.testing ARGS`` is morph's console script with the weight-free test plugins
registered (geometry ``tiny``, diffusion ``fake``); :class:`MorphProcess` starts it.
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["WAIT_S", "MorphProcess", "folder_hash", "morph", "no_half_written", "one_line", "run_cli"]

WAIT_S = 300  # the longest wait for a file; the commands exit long before on any machine that runs a suite


def morph(monkeypatch, *args) -> int:
    """Run ``morph ARGS`` in this process through ``morph_cli.app.main``; returns the exit code.

    ``monkeypatch``: pytest's fixture (``sys.argv`` and ``MORPH_DEBUG`` are restored after the test).
    """
    import pytest

    from .app import main

    monkeypatch.setattr(sys, "argv", ["morph", *map(str, args)])
    monkeypatch.setenv("MORPH_DEBUG", "0")  # recorded, so the "1" that `--debug` sets is undone after the test
    with pytest.raises(SystemExit) as exit_info:
        main()
    return exit_info.value.code or 0


def run_cli(*args):
    """Invoke the morph Typer app in-process; returns typer's ``Result`` (exceptions captured, not printed)."""
    from typer.testing import CliRunner

    from .app import app

    return CliRunner().invoke(app, [str(a) for a in args])


def folder_hash(folder: Path) -> dict:
    """relative path -> SHA-256 of every file under ``folder``: what a user would compare."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(Path(folder).rglob("*")) if p.is_file()}


def one_line(text: str) -> str:
    """``text`` with rich's line wrapping undone."""
    return " ".join(text.split())


def no_half_written(folder: Path) -> list[str]:
    """Temporary files or folders of the atomic writes left behind (``.tmp-*``, ``.old-*``)."""
    return [p.name for p in Path(folder).rglob("*") if p.name.startswith((".tmp-", ".old-"))]


class MorphProcess:
    """``morph ARGS`` (with the tiny test plugins) as a subprocess whose stdout and stderr go to files
    under ``tmp`` (a full pipe never blocks it)."""

    def __init__(self, tmp: Path, *args: str) -> None:
        self.out, self.err = Path(tmp) / "stdout.txt", Path(tmp) / "stderr.txt"
        env = {**os.environ, "MORPH_DEBUG": "0", "PYTHONUNBUFFERED": "1"}
        with open(self.out, "wb") as out, open(self.err, "wb") as err:
            self.process = subprocess.Popen([sys.executable, "-m", __name__, *map(str, args)],
                                            cwd=tmp, env=env, stdout=out, stderr=err)

    def wait_for(self, path: Path, check=lambda p: p.is_file()) -> None:
        """Until ``check(path)``; fails with the command's stderr if it ends first or ``WAIT_S`` passes."""
        deadline = time.monotonic() + WAIT_S
        while not check(path):
            assert self.process.poll() is None, f"morph ended ({self.process.returncode}) first: {self.stderr()}"
            assert time.monotonic() < deadline, f"{path} did not appear: {self.stderr()}"
            time.sleep(0.05)

    def ctrl_c(self, times: int) -> int:
        """Press Ctrl-C ``times`` times; a second press waits until the first was seen (its notice printed,
        or the command gone), as two signals sent at once may reach Python as one."""
        for press in range(times):
            if press:
                deadline = time.monotonic() + WAIT_S
                while self.process.poll() is None and "Ctrl-C again" not in self.stderr() \
                        and time.monotonic() < deadline:
                    time.sleep(0.02)
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
        return self.process.wait(timeout=WAIT_S)

    def stderr(self) -> str:
        return self.err.read_text(errors="replace")


def _tiny_morph() -> None:
    """``morph`` with the tiny test plugins registered (what ``python -m morph_cli.testing`` runs)."""
    from morph.registry import register_plugin
    from morph.testing.fakes import FakeDiffusionPrior
    from morph.testing.tiny_prior import TinyPrior

    from .app import main

    register_plugin("geometry", TinyPrior)
    register_plugin("diffusion", FakeDiffusionPrior)
    main()


if __name__ == "__main__":
    _tiny_morph()
