"""A layer's surface constants (roughness, metalness) from its MakeHuman material file (``.mhmat``).

The file's keys, as MPFB2 documents them (``docs/fileformats/mhmat.md``): MPFB2's own materials may
write ``roughness`` and ``metallic``; MakeHuman 1.x's (every system asset) write ``shininess`` in
[0, 1] instead, the glossiness of its Phong-style shaders. morph reads ``roughness`` where present,
else ``1 − shininess`` (a glossy 0.96 hair -> 0.04, a 0.5 cloth -> 0.5), and ``metallic`` else 0;
without a material file, MakeHuman's default shininess 0.5 (roughness 0.5). Only these keys are
read; textures named there are not (the image files are not distributed with the geometry).
"""

from __future__ import annotations

from dataclasses import dataclass

from .binding import Binding

__all__ = ["LayerSurface", "layer_surface"]

#: MakeHuman's default shininess (``material.py``: ``Material.shininess`` starts at 0.5)
DEFAULT_SHININESS = 0.5


@dataclass(frozen=True)
class LayerSurface:
    roughness: float
    metalness: float
    source: str


def _clamp(value: float) -> float:
    return min(1.0, max(0.0, float(value)))


def layer_surface(binding: Binding) -> LayerSurface:
    """Roughness and metalness of the layer ``binding`` names a ``material`` for (module doc)."""
    path = binding.material
    if path is None or not path.is_file():
        return LayerSurface(1.0 - DEFAULT_SHININESS, 0.0, "no material file: MakeHuman's default shininess 0.5")
    values: dict[str, float] = {}
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        words = line.split()
        if len(words) == 2 and words[0] in ("roughness", "metallic", "shininess"):
            try:
                values[words[0]] = float(words[1])
            except ValueError:
                continue
    metalness = _clamp(values.get("metallic", 0.0))
    if "roughness" in values:
        return LayerSurface(_clamp(values["roughness"]), metalness, f"{path.name}: roughness")
    shininess = values.get("shininess", DEFAULT_SHININESS)
    return LayerSurface(_clamp(1.0 - shininess), metalness, f"{path.name}: 1 - shininess {shininess:g}")
