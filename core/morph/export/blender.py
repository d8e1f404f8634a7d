"""Finding Blender and running a script inside it (headless), for exporters written with Blender's own code.

Blender is found, in this order: the executable named by ``MORPH_BLENDER``; ``blender`` on PATH
(Debian: ``apt-get install blender``); the ``bpy`` module of this Python (the ``bpy`` wheel from
PyPI, ``pip install bpy``, which needs its own Python version). ``morph doctor`` reports the same
finding (:func:`blender_check`). A script runs as ``blender --background --factory-startup
--python-exit-code 1 --python SCRIPT -- ARGS`` (or ``python SCRIPT -- ARGS`` with the wheel), so a
Python error inside Blender is a non-zero exit, and user preferences and add-ons of this machine
do not change what is written.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import ExternalToolError, MissingDependencyError

__all__ = ["Blender", "find_blender", "blender_version", "run_blender_script", "INSTALL_HINT", "ENV_VAR",
           "blender_python_problem", "NUMPY_HINT"]

#: the environment variable naming a Blender executable
ENV_VAR = "MORPH_BLENDER"
INSTALL_HINT = ("install it (apt-get install blender, or https://www.blender.org/download/, or pip install bpy) "
                f"or put it on PATH / set {ENV_VAR}")


@dataclass(frozen=True)
class Blender:
    """A Blender that runs scripts: ``command``, the argv before ``SCRIPT -- ARGS``; ``where``, how it was found."""

    command: tuple[str, ...]
    where: str

    def argv(self, script: Path, *args: str) -> list[str]:
        return [*self.command, str(script), "--", *args]


def find_blender(purpose: str = "this export") -> Blender:
    """The Blender to run (see the module doc); ``MissingDependencyError`` (one line, how to get it) when none."""
    named = os.environ.get(ENV_VAR, "").strip()
    if named:
        path = shutil.which(named) or (named if Path(named).is_file() and os.access(named, os.X_OK) else None)
        if path is None:
            raise MissingDependencyError(f"{ENV_VAR}={named} is not an executable file; {purpose} needs Blender: "
                                         f"point {ENV_VAR} at the blender executable, or unset it to use PATH")
        return Blender(_binary_command(path), f"{path} ({ENV_VAR})")
    path = shutil.which("blender")
    if path is not None:
        return Blender(_binary_command(path), path)
    if importlib.util.find_spec("bpy") is not None:
        return Blender((sys.executable,), f"the bpy module of {sys.executable}")
    raise MissingDependencyError(f"{purpose} needs Blender, which is not installed: {INSTALL_HINT}")


def _binary_command(path: str) -> tuple[str, ...]:
    return (path, "--background", "--factory-startup", "--python-exit-code", "1", "--python")


def blender_environment() -> dict[str, str]:
    """The environment Blender runs in: this one, with morph's virtual environment first on PATH.

    Debian's Blender uses the system's Python, and takes the site-packages of the virtual
    environment whose ``python3`` is first on PATH; its glTF importer needs numpy, which Debian's
    blender package does not install but morph's environment has. Running morph without activating
    its environment (``venv/bin/morph``) then works as with it.
    """
    env = dict(os.environ)
    if sys.prefix != sys.base_prefix:
        env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def blender_version(blender: Blender, timeout: float = 60.0) -> str:
    """``Blender 3.4.1`` (the first line Blender prints), or the bpy module's version."""
    if blender.command[0] == sys.executable:
        import bpy  # noqa: F401 - the wheel

        return "Blender " + ".".join(str(v) for v in bpy.app.version) + " (bpy module)"
    proc = subprocess.run([blender.command[0], "--version"], capture_output=True, text=True, timeout=timeout)
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    return lines[0].strip() if lines else f"exit status {proc.returncode}"


#: what Blender's glTF importer needs in Blender's own Python, which Debian's blender package does not install
NUMPY_HINT = ("Blender's glTF importer needs numpy in Blender's Python: apt-get install python3-numpy (Debian's "
              "blender does not pull it in)")


def blender_python_problem(blender: Blender, timeout: float = 120.0) -> str:
    """Why Blender's Python cannot import the GLB (numpy missing), or '' when it can."""
    if blender.command[0] == sys.executable:
        return "" if importlib.util.find_spec("numpy") is not None else NUMPY_HINT
    try:
        proc = subprocess.run([*blender.command[:-1], "--python-expr", "import numpy"], capture_output=True,
                              text=True, timeout=timeout, env=blender_environment())
    except subprocess.TimeoutExpired:
        return f"Blender ({blender.where}) did not start within {timeout:.0f} s"
    return NUMPY_HINT if proc.returncode != 0 and "numpy" in proc.stdout + proc.stderr else ""


def run_blender_script(script: Path, *args: str, what: str, timeout: float = 900.0,
                       blender: Blender | None = None) -> str:
    """Run ``script`` inside Blender with ``args`` after ``--``; its stdout. A failure is an ``ExternalToolError``
    naming ``what`` and Blender's last error lines."""
    blender = blender or find_blender(what)
    try:
        proc = subprocess.run(blender.argv(script, *args), capture_output=True, text=True, timeout=timeout,
                              env=blender_environment())
    except subprocess.TimeoutExpired as exc:
        raise ExternalToolError(f"{what}: Blender ({blender.where}) took over {timeout:.0f} s; "
                                f"check that it starts with `blender --background --version`") from exc
    if proc.returncode != 0:
        if "No module named 'numpy'" in proc.stdout + proc.stderr:
            raise ExternalToolError(f"{what}: {NUMPY_HINT}")
        lines = [line for line in (proc.stderr + proc.stdout).splitlines() if line.strip()]
        tail = " | ".join(lines[-6:]) or f"exit status {proc.returncode}"
        raise ExternalToolError(f"{what}: Blender ({blender.where}) failed: {tail}")
    return proc.stdout
