"""Write installed-distribution metadata (``*.dist-info``) into a folder on sys.path.

This is exactly what pip leaves behind, so ``importlib.metadata`` (and thus the registry)
sees these as real installed plugins — used to test broken and duplicate third-party plugins.
"""

from __future__ import annotations

from pathlib import Path


def write_distribution(site: Path, name: str, entry_points: dict[str, dict[str, str]],
                       modules: dict[str, str] | None = None, version: str = "0.1.0") -> None:
    dist_info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    dist_info.mkdir(parents=True, exist_ok=True)
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = []
    for group, items in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{key} = {value}" for key, value in items.items()]
    (dist_info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for module, source in (modules or {}).items():
        (site / f"{module}.py").write_text(source)


_UNINSTALLED = '''
import importlib.metadata as _metadata
import sys as _sys

_all_distributions = _metadata.distributions


def _distributions(**kwargs):
    return (d for d in _all_distributions(**kwargs) if d.metadata["Name"] != {dist!r})


class _NotInstalled:
    """Imports of the package fail as they do once pip has removed it."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname == {package!r} or fullname.startswith({package!r} + "."):
            raise ModuleNotFoundError(f"No module named {{fullname!r}}", name=fullname)
        return None


_metadata.distributions = _distributions
_sys.meta_path.insert(0, _NotInstalled())
'''


def morph_without(dist: str, package: str, *args: str, env: dict | None = None):
    """Run ``morph ARGS`` in a subprocess that sees ``dist`` as uninstalled: its metadata (and so its
    entry points) hidden and ``import package`` failing — what ``pip uninstall`` leaves, without
    the minute a scratch virtual environment takes."""
    import os
    import subprocess
    import sys

    code = _UNINSTALLED.format(dist=dist, package=package) + (
        f"\n_sys.argv = ['morph', *{list(args)!r}]\nfrom morph_cli.app import main\nmain()\n")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=dict(os.environ, COLUMNS="200", **(env or {})))
