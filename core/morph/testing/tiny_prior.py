"""A tiny synthetic rigged prior for tests, examples and benchmarks of everything downstream.

``make_tiny_linear_model()`` builds, in milliseconds and without any data files, a
:class:`~morph.prior.LinearModel` that exercises every per-vertex attribute a real prior has:

* a closed "house" mesh (9 vertices): a box with a quad floor and four quad walls and a roof of
  four triangles — 5 quads + 4 triangles, 14 render triangles, counter-clockwise from outside;
* UVs on two UDIM tiles (walls and floor in 1001, roof in 1002) with seams, so per-corner UV
  indices differ from vertex indices;
* a 10-joint tree (root, hips, spine, chest, neck, head, arm_l, arm_r, leg_l, leg_r — a vertex
  needs nine distinct joints to carry nine influences), skin slots I = 9, the apex weighted by
  nine joints like MakeHuman's most-influenced vertices, the others by three;
* joints linear in the coefficients (a fixed vertex regressor applied to mean and basis), so two
  shapes have two skeletons;
* K = 4 components (height, width, two seeded random ones) with asymmetric bounds, and two
  expressions ("jawOpen", "roofUp").

World frame as everywhere: z-up, metres, front faces −y. ``TinyPrior`` wraps it as the
geometry plugin ``tiny``; ``registered_tiny_prior()`` registers it for the duration of a block.
"""

from __future__ import annotations

import contextlib
import hashlib
from dataclasses import dataclass
from typing import Iterator, Sequence

import numpy as np
import torch

from ..prior import LinearModel, LinearPrior
from ..types import MeshTopology

__all__ = ["make_tiny_linear_model", "TinyPrior", "registered_tiny_prior", "tiny_textures", "write_tiny_run",
           "TINY_JOINT_NAMES", "TINY_EXPRESSION_NAMES", "TINY_RUN", "TINY_EXAMPLE_RUN"]

TINY_JOINT_NAMES = ("root", "hips", "spine", "chest", "neck", "head", "arm_l", "arm_r", "leg_l", "leg_r")
TINY_JOINT_PARENTS = (-1, 0, 1, 2, 3, 4, 3, 3, 1, 1)
TINY_EXPRESSION_NAMES = ("jawOpen", "roofUp")

#: config overrides of a real run on the test plugins (geometry ``tiny``, diffusion ``fake`` with 4 views;
#: the ``tiny_plugins`` fixture registers both): 4 steps, 32² for 2 steps then 64², a small hash table, no previews
TINY_RUN = ("geometry.name=tiny", "diffusion.name=fake", "diffusion.num_views=4", "run.prompt=a small house",
            "run.device=cpu", "optim.iterations=4", "schedule.low_resolution=32", "schedule.high_resolution=64",
            "schedule.low_resolution_steps=2", "appearance.log2_table_size=12", "run.texture_resolution=32",
            "run.turntable_resolution=32", "run.preview_resolution=32", "run.preview_every=0",
            "run.checkpoint_every=2")

#: config overrides of a real run on installed plugins with tiny random weights (the example prior, the
#: torch renderer and the tiny SD 1.5 of ``morph dev tiny-models``): 2 steps at 16 then 32 px, one view
TINY_EXAMPLE_RUN = (
    "geometry.name=example", "geometry.rings=4", "geometry.segments=6",
    "renderer.name=torch", "diffusion.name=sd15",
    "optim.iterations=2", "schedule.low_resolution=16", "schedule.high_resolution=32",
    "schedule.low_resolution_steps=1", "camera.num_views=1",
    "appearance.levels=2", "appearance.log2_table_size=8",
    "run.texture_resolution=16", "run.turntable_resolution=32", "run.preview_every=0",
    "run.checkpoint_every=1", "run.device=cpu", "sds.negative_prompt=''",
)

_HALF_WIDTH, _WALL_HEIGHT, _APEX_HEIGHT = 0.1, 0.2, 0.3

# Polygons, counter-clockwise seen from outside: floor, walls front/right/back/left, roof.
_POLYGONS = [[0, 3, 2, 1], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7],
             [4, 5, 8], [5, 6, 8], [6, 7, 8], [7, 4, 8]]
# UV indices per corner: walls are one strip of 5×2 UVs (index row·5 + column; the strip closes
# with a seam at vertex 0), the floor has its own island, the roof lives in tile 1002.
_POLYGON_UVS = [[10, 11, 12, 13], [0, 1, 6, 5], [1, 2, 7, 6], [2, 3, 8, 7], [3, 4, 9, 8],
                [15, 16, 14], [16, 17, 14], [17, 18, 14], [18, 15, 14]]
_UVS = ([(0.05 + 0.225 * c, 0.05) for c in range(5)] + [(0.05 + 0.225 * c, 0.45) for c in range(5)]
        + [(0.3, 0.6), (0.3, 0.9), (0.7, 0.9), (0.7, 0.6)]
        + [(1.5, 0.5), (1.1, 0.1), (1.9, 0.1), (1.9, 0.9), (1.1, 0.9)])

# Skin: (vertex, joint, weight); the apex (vertex 8) has nine influences.
_SKIN = {0: [(9, 0.7), (0, 0.2), (1, 0.1)], 3: [(9, 0.7), (0, 0.2), (1, 0.1)],
         1: [(8, 0.7), (0, 0.2), (1, 0.1)], 2: [(8, 0.7), (0, 0.2), (1, 0.1)],
         4: [(7, 0.5), (3, 0.3), (2, 0.2)], 7: [(7, 0.5), (3, 0.3), (2, 0.2)],
         5: [(6, 0.5), (3, 0.3), (2, 0.2)], 6: [(6, 0.5), (3, 0.3), (2, 0.2)],
         8: [(5, 0.3), (4, 0.2), (3, 0.1), (2, 0.08), (1, 0.07), (6, 0.07), (7, 0.07), (8, 0.06), (9, 0.05)]}
_SKIN_SLOTS = 9


def _vertices() -> torch.Tensor:
    a, h = _HALF_WIDTH, _WALL_HEIGHT
    ring = [(-a, -a), (a, -a), (a, a), (-a, a)]
    verts = [(x, y, 0.0) for x, y in ring] + [(x, y, h) for x, y in ring] + [(0.0, 0.0, _APEX_HEIGHT)]
    return torch.tensor(verts, dtype=torch.float32)


def _joint_regressor() -> torch.Tensor:
    """[J, N] rows summing to 1: each joint is a fixed average of vertices."""
    bottom, top = [0, 1, 2, 3], [4, 5, 6, 7]
    rows = np.zeros((len(TINY_JOINT_NAMES), 9))
    rows[0, bottom] = 0.25
    for joint, top_share in ((1, 0.25), (2, 0.5), (3, 0.75)):
        rows[joint, bottom], rows[joint, top] = (1 - top_share) / 4, top_share / 4
    rows[4, top] = 0.25
    rows[5, 8] = 1.0
    rows[6, [5, 6]] = rows[7, [4, 7]] = rows[8, [1, 2]] = rows[9, [0, 3]] = 0.5
    return torch.tensor(rows, dtype=torch.float32)


def _triangulate(polygons: list[list[int]], polygon_uvs: list[list[int]]):
    triangles, triangle_uvs, triangle_polygon = [], [], []
    for index, (polygon, uv) in enumerate(zip(polygons, polygon_uvs)):
        for k in range(1, len(polygon) - 1):
            triangles.append([polygon[0], polygon[k], polygon[k + 1]])
            triangle_uvs.append([uv[0], uv[k], uv[k + 1]])
            triangle_polygon.append(index)
    return torch.tensor(triangles), torch.tensor(triangle_uvs), torch.tensor(triangle_polygon)


def _skin() -> tuple[torch.Tensor, torch.Tensor]:
    joints = torch.zeros(9, _SKIN_SLOTS, dtype=torch.int64)
    weights = torch.zeros(9, _SKIN_SLOTS, dtype=torch.float32)
    for vertex, influences in _SKIN.items():
        for slot, (joint, weight) in enumerate(influences):
            joints[vertex, slot], weights[vertex, slot] = joint, weight
    return joints, weights / weights.sum(dim=1, keepdim=True)


def make_tiny_linear_model(seed: int = 0) -> LinearModel:
    """The tiny rigged, expressive, two-tile prior described in the module docstring."""
    mean = _vertices()
    generator = torch.Generator().manual_seed(seed)
    height = torch.zeros_like(mean)
    height[:, 2] = 0.2 * mean[:, 2]
    width = torch.zeros_like(mean)
    width[:, 0] = 0.2 * mean[:, 0]
    random = 0.01 * torch.randn(2, *mean.shape, generator=generator)
    basis = torch.cat([height[None], width[None], random])
    triangles, triangle_uvs, triangle_polygon = _triangulate(_POLYGONS, _POLYGON_UVS)
    expressions = torch.zeros(len(TINY_EXPRESSION_NAMES), *mean.shape)
    expressions[0, [0, 1], 2] = -0.02
    expressions[1, 8, 2] = 0.03
    skin_joints, skin_weights = _skin()
    topology = MeshTopology(
        triangles=triangles,
        polygon_sizes=torch.tensor([len(p) for p in _POLYGONS]),
        polygon_vertices=torch.tensor([v for p in _POLYGONS for v in p]),
        uvs=torch.tensor(_UVS, dtype=torch.float32),
        polygon_uvs=torch.tensor([t for p in _POLYGON_UVS for t in p]),
        triangle_uvs=triangle_uvs, triangle_polygon=triangle_polygon, num_vertices=mean.shape[0],
        skin_joints=skin_joints, skin_weights=skin_weights,
        joint_names=TINY_JOINT_NAMES, joint_parents=TINY_JOINT_PARENTS,
        expression_names=TINY_EXPRESSION_NAMES, expression_deltas=expressions,
        vertex_groups={"top": torch.tensor([8]), "bottom": torch.tensor([0, 1, 2, 3])})
    regressor = _joint_regressor()
    return LinearModel(
        mean=mean, basis=basis,
        lower=torch.tensor([-2.0, -1.5, -1.0, -3.0]), upper=torch.tensor([3.0, 1.5, 2.0, 1.0]),
        topology=topology, joint_mean=regressor @ mean,
        joint_basis=torch.einsum("jn,knc->kjc", regressor, basis),
        metadata={"name": "tiny", "source": "morph.testing.tiny_prior", "seed": seed, "basis_units": "metres"})


def _model_version(model: LinearModel) -> str:
    digest = hashlib.sha256()
    for tensor in (model.mean, model.basis, model.lower, model.upper):
        digest.update(tensor.numpy().tobytes())
    return digest.hexdigest()[:16]


class TinyPrior(LinearPrior):
    """The tiny house-shaped prior (see ``morph.testing.tiny_prior``) as geometry plugin ``tiny``."""

    name = "tiny"
    api_version = 1
    description = "Tiny synthetic rigged prior for tests: 9 vertices, 2 UDIM tiles, 10 joints, 2 expressions."
    prompt_template = "{prompt}"

    @dataclass
    class Config:
        seed: int = 0  # seeds the two random components

    def load_model(self, config) -> tuple[LinearModel, str]:
        model = make_tiny_linear_model(config.seed)
        return model, _model_version(model)


@contextlib.contextmanager
def registered_tiny_prior(plugin_class: type = TinyPrior, name: str | None = None) -> Iterator[type]:
    """Register ``plugin_class`` as a geometry plugin inside the block; unregister afterwards."""
    from ..registry import register_plugin, unregister_plugin

    name = name or plugin_class.name
    register_plugin("geometry", plugin_class, name=name)
    try:
        yield plugin_class
    finally:
        unregister_plugin("geometry", name)


def tiny_textures(topology: MeshTopology, size: int = 16, seed: int = 0) -> dict[int, np.ndarray]:
    """One non-constant uint8 [size, size, 3] texture per UDIM tile of ``topology`` (seeded)."""
    rng = np.random.default_rng(seed)
    ramp = np.linspace(0, 255, size, dtype=np.float64)
    textures = {}
    for tile in topology.udim_tiles:
        base = rng.uniform(0, 255, size=3)
        image = (base[None, None, :] * 0.5 + ramp[None, :, None] * 0.25 + ramp[:, None, None] * 0.25)
        textures[tile] = np.clip(image, 0, 255).astype(np.uint8)
    return textures


def write_tiny_run(folder, coefficients=None, texture_seed: int = 0, prior: LinearPrior | None = None,
                   run_seed: int = 0, wear: Sequence[str] = ()):
    """A complete run folder of the tiny prior (``morph.run.folder`` layout) without optimising.

    The prior must be registered (``registered_tiny_prior()``) for the folder to be loaded back.
    ``coefficients``: [K] (default: a fixed non-zero shape). ``wear``: layers the prior wears
    (``geometry.wear``, e.g. ``["apron", "cap"]`` of :mod:`morph.testing.tiny_layers`, whose catalogue
    must be registered: ``registered_tiny_layers``). Returns the folder.
    """
    from omegaconf import OmegaConf

    from ..layers import dress
    from ..prior import box_inverse
    from ..run.writer import plugins_lock, write_run_outputs

    prior = dress(prior or TinyPrior(), list(wear))
    if coefficients is None:
        coefficients = torch.tensor([0.5, -0.3, 0.2, 0.1])
    coefficients = torch.as_tensor(coefficients, dtype=torch.float32)
    lower, upper = prior.bounds
    geometry = {"name": prior.name, "seed": prior.config.seed, **({"wear": list(wear)} if wear else {})}
    config = OmegaConf.create({"geometry": geometry,
                               "run": {"seed": run_seed}, "optim": {"clip_box": True}})
    field_state = {"encoding.table": torch.arange(8, dtype=torch.float32) * (texture_seed + 1)}
    if wear:  # a dressed run's field.pt holds a field per part (appearance.per_part), the body first
        field_state = {f"parts.{part}.encoding.table": torch.arange(8, dtype=torch.float32) * (texture_seed + 1) + index
                       for index, part in enumerate((prior.inner.name, *wear))}
    return write_run_outputs(folder, prior, coefficients, box_inverse(coefficients, lower, upper),
                             tiny_textures(prior.topology, seed=texture_seed), field_state, config,
                             plugins_lock(config), None)
