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
