"""Which compiled CPU kernels still have to be compiled: what the engine announces before a first CPU step.

numba compiles a kernel on its first call and caches the machine code next to its module
(``__pycache__``, or numba's user cache where that is read-only), so only the first run after an
install or an upgrade pays for it: about a second per kernel, some 25 s for a first CPU step.
The engine says so before that step rather than leaving a silent stall.
"""

from __future__ import annotations

import importlib
import os

__all__ = ["kernel_modules", "uncached_kernels"]


def kernel_modules() -> tuple[str, ...]:
    """The modules of the registered ops' compiled code (the core's and the imported plugins')."""
    from .registry import registered

    names: list[str] = []
    for entry in registered().values():
        names += [name for name in entry.modules if name not in names]
    return tuple(names)


def uncached_kernels(modules: tuple[str, ...] | None = None) -> list[str] | None:
    """``module.function`` of each kernel with no cache index on disk (of ``modules``, default
    :func:`kernel_modules`); None when numba is missing or its cache layout is not the one known
    here (then nothing can be said)."""
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:
        return None
    missing: list[str] = []
    for name in kernel_modules() if modules is None else modules:
        module = importlib.import_module(name)
        for attribute, value in vars(module).items():
            if not isinstance(value, CPUDispatcher) or value.targetoptions.get("inline") == "always":
                continue  # inlined helpers are compiled into their callers, never on their own
            try:
                index = value._cache._cache_file._index_path  # numba's FunctionCache (private layout)
            except AttributeError:
                return None
            if not os.path.exists(index):
                missing.append(f"{name.rsplit('.', 1)[-1]}.{attribute}")
    return missing
