"""``morph doctor``: is this machine ready to run morph, and what to do where it is not.

Each :class:`Check` is one line: ok or missing, what was found, and the command that fixes it.
The core checks what it owns — torch and CUDA, the OpenGL/EGL context of the ``moderngl``
renderer (through the registry, in a subprocess so a crashing GL driver cannot take doctor down),
the prior cache, the glTF validator, Blender (for FBX export), Ray — and every plugin adds its own through the
``morph_doctor_checks`` hook (e.g. morph-diffusion: which weights are in the Hugging Face cache).
Nothing is downloaded and no model is loaded.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from dataclasses import asdict, dataclass
from typing import Any, Callable

__all__ = ["Check", "run_checks", "core_checks", "cuda_install_command"]


@dataclass(frozen=True)
class Check:
    """One line of ``morph doctor``.

    Attributes:
        name: what is checked, e.g. "torch", "CUDA", "weights: sd15".
        ok: found and usable.
        detail: what was found (a version, a path, a renderer string) or why it is missing.
        fix: the command (or setting) that fixes a missing item; empty when ok.
    """

    name: str
    ok: bool
    detail: str
    fix: str = ""

    @property
    def status(self) -> str:
        return "ok" if self.ok else "missing"

    def as_dict(self) -> dict:
        return {"name": self.name, "status": self.status, **{k: v for k, v in asdict(self).items() if k != "name"}}


def _guarded(name: str, check: Callable[[], list[Check]]) -> list[Check]:
    """A check that raises becomes a missing line instead of ending doctor."""
    try:
        return check()
    except Exception as exc:  # noqa: BLE001 - doctor reports every failure, of any kind
        return [Check(name, False, f"the check itself failed: {type(exc).__name__}: {exc}",
                      "run with --debug and report it")]


def _torch() -> list[Check]:
    if importlib.util.find_spec("torch") is None:
        return [Check("torch", False, "not installed", "pip install torch")]
    import torch

    checks = [Check("torch", True, f"{torch.__version__} ({torch.get_num_threads()} CPU threads)")]
    if torch.cuda.is_available():
        devices = [f"cuda:{i} {torch.cuda.get_device_name(i)}" for i in range(torch.cuda.device_count())]
        checks.append(Check("CUDA", True, f"CUDA {torch.version.cuda}: " + ", ".join(devices)))
    elif torch.version.cuda:
        checks.append(Check("CUDA", False, f"no CUDA device visible (torch built for CUDA {torch.version.cuda}); "
                                           f"runs use the CPU (much slower)",
                            "check the NVIDIA driver with `nvidia-smi`, and that CUDA_VISIBLE_DEVICES is unset "
                            "or names a GPU"))
    else:
        checks.append(Check("CUDA", False, "no CUDA device (a CPU-only torch build); runs use the CPU (much slower)",
                            f"on a machine with an NVIDIA GPU, replace it with PyPI's CUDA build (README, Install): "
                            f"{cuda_install_command(torch.__version__)}"))
    return checks


def cuda_install_command(version: str) -> str:
    """The command that swaps a CPU-only torch for PyPI's CUDA build of the same version (README, Install).

    ``pip install -r requirements.txt`` alone keeps an installed ``2.13.0+cpu``: it satisfies the
    ``torch==2.13.0`` pin, so the CPU build is removed first.
    """
    return f"pip uninstall -y torch && pip install torch=={version.split('+')[0]}"


_GL_PROBE = """
import json
from morph.config import default_plugin
print(json.dumps({"renderer": default_plugin("renderer", "moderngl").gl_renderer}))
"""


def _opengl(timeout: float = 60.0) -> list[Check]:
    from .registry import has_plugin

    name = "OpenGL/EGL (moderngl renderer)"
    if not has_plugin("renderer", "moderngl"):
        return [Check(name, False, "the moderngl renderer is not installed (the torch renderer needs no GL)",
                      "pip install -e plugins/morph-renderers (or pip install morph-renderers)")]
    try:
        proc = subprocess.run([sys.executable, "-c", _GL_PROBE], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return [Check(name, False, f"creating a GL context took over {timeout:.0f} s",
                      "use --renderer torch, or check the GPU driver / EGL installation")]
    if proc.returncode == 0:
        renderer = json.loads(proc.stdout.strip().splitlines()[-1])["renderer"]
        return [Check(name, True, f"GL_RENDERER {renderer}")]
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    reason = lines[-1] if lines else f"exit status {proc.returncode}"
    return [Check(name, False, f"no GL context: {reason}",
                  "Debian/Ubuntu: apt-get install libegl1 libgl1 libegl-mesa0; or use --renderer torch")]


def _priors() -> list[Check]:
    from .paths import cache_dir
    from .registry import list_plugins

    folder = cache_dir("priors")
    files = sorted(folder.glob("*.safetensors")) if folder.is_dir() else []
    checks = []
    for info in list_plugins("geometry"):
        own = [f for f in files if f.name.startswith(f"{info.name}-")]
        if own:
            sizes = ", ".join(f"{f.name} ({f.stat().st_size / 1e6:.0f} MB)" for f in own)
            checks.append(Check(f"prior: {info.name}", True, f"cached in {folder}: {sizes}"))
    if not files:
        checks.append(Check("prior cache", False, f"no prior is built yet in {folder} (MORPH_CACHE_DIR); the "
                                                  "first run builds its prior (minutes)",
                            "morph prior build sampler:body (or run once; see morph prior --help)"))
    return checks


def _gltf_validator() -> list[Check]:
    from .errors import MorphError
    from .export.validate import INSTALL_HINT, find_node, find_validator

    name = "glTF validator"
    try:
        node = find_node()
    except MorphError as exc:
        return [Check(name, False, str(exc), "apt-get install nodejs, then npm install gltf-validator")]
    try:
        return [Check(name, True, f"{find_validator()} (node: {node})")]
    except MorphError as exc:
        return [Check(name, False, str(exc).split(";")[0], INSTALL_HINT)]


def _ray() -> list[Check]:
    if importlib.util.find_spec("ray") is None:
        return [Check("Ray", False, "not installed; `morph batch` runs locally without it",
                      "pip install 'morph[batch]' (or pip install 'ray>=2.9')")]
    from importlib import metadata

    address = os.environ.get("RAY_ADDRESS", "")
    return [Check("Ray", True, f"{metadata.version('ray')}" + (f", RAY_ADDRESS={address}" if address else
                                                              ", no RAY_ADDRESS (batch starts a local cluster)"))]


def _blender() -> list[Check]:
    from .errors import MissingDependencyError
    from .export.blender import ENV_VAR, blender_python_problem, blender_version, find_blender

    name = "Blender (FBX export)"
    try:
        blender = find_blender("FBX export")
    except MissingDependencyError as exc:
        if os.environ.get(ENV_VAR, "").strip():  # a bad MORPH_BLENDER: the message says what to change
            return [Check(name, False, str(exc).split(";")[0], f"point {ENV_VAR} at the blender executable, or unset it")]
        return [Check(name, False, "not found (blender on PATH, MORPH_BLENDER, or the bpy module); morph export "
                                   "--format fbx needs it",
                      f"apt-get install blender (or https://www.blender.org/download/, or pip install bpy); "
                      f"or set {ENV_VAR}")]
    found = f"{blender_version(blender)}: {blender.where}"
    problem = blender_python_problem(blender)
    if problem:
        return [Check(name, False, f"{found}, but its Python has no numpy", problem.split(": ", 1)[-1])]
    return [Check(name, True, found)]


def core_checks() -> list[Check]:
    checks: list[Check] = []
    for name, check in (("torch", _torch), ("OpenGL/EGL", _opengl), ("priors", _priors),
                        ("glTF validator", _gltf_validator), ("Blender", _blender), ("Ray", _ray)):
        checks += _guarded(name, check)
    return checks


def _plugin_checks(config: Any = None) -> list[Check]:
    from .hooks import get_plugin_manager, hook_load_errors

    checks = [Check("hooks", False, error, "reinstall or fix that distribution (pip install --force-reinstall …)")
              for error in hook_load_errors()]
    for result in get_plugin_manager().hook.morph_doctor_checks(config=config):
        checks += [item if isinstance(item, Check) else Check(**item) for item in result or []]
    return checks


def run_checks(config: Any = None) -> list[Check]:
    """Every core check, then those of the installed plugins (hook ``morph_doctor_checks``).

    ``config``: a resolved run config, so plugins check the weights it names (else their defaults).
    """
    return core_checks() + _guarded("plugin checks", lambda: _plugin_checks(config))
