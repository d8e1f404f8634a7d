"""Lazy re-exports for package ``__init__`` modules (the pattern of scientific-python's lazy_loader).

``import morph`` must not import torch (``morph --help`` starts in < 0.5 s), yet users want
``morph.MeshTopology``; each package therefore names its exports and imports them on first use.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable, Mapping

__all__ = ["attach"]


def attach(package: str, exports: Mapping[str, str], eager: tuple[str, ...] = ()
           ) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``__getattr__, __dir__, __all__ = attach(__name__, {"Name": "pkg.module", ...})``.

    ``eager``: names the package defines itself, listed in ``__all__`` too.
    """
    names = [*eager, *sorted(exports)]
    namespace = importlib.import_module(package).__dict__

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value  # later lookups skip __getattr__
        return value

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__, names
