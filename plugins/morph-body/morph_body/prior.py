"""``body``: a rigged humanoid 3DMM built from MakeHuman shapes (see ``morph_body.sampler``).

First use samples the dataset through anny, runs morph's builder (PCA, K components, AABB,
joints carried through the PCA) and caches the prior file under
``morph.paths.cache_dir("priors")``; every later construction only reads that file (well under
a second) and never imports anny. ``Config.path`` loads an explicit prior file instead (e.g. one
made with ``morph prior build sampler:body -o body.safetensors``).

What a generated body carries: 13,718 vertices; 13,710 quads for export (27,420 render
triangles, a fan split of the same quads, so both index one vertex set); one UV tile (1001)
with per-corner UVs; the rig chosen by ``rig`` (default the 104-bone ``anny`` rig; also
MPFB2's ``default``, ``game_engine`` (Unreal mannequin names), ``mixamo`` and ``cmu_mb``, each
with its own skin weights, all influences kept) whose bone heads follow the shape, its
humanoid bone map and its measured rest pose (``rig``, ``humanoid_bones``, ``rest_pose``); the 52 ARKit facial actions as expression targets; vertex groups
(``nose_tip``, ``head``, ``body``, ``hand.L``/``hand.R``, ``foot.L``/``foot.R``, ``eye.L``/``eye.R``,
``mouth_cavity``, ``tongue``); material regions (skin, ears, fingernails, genitals, lips, nipple,
toenails, eyes) with MPFB2's roughness, read from anny's data when the ORM texture is baked
(:mod:`morph_body.regions`). Frame: z-up, metres, facing −y, feet on z = 0.

Its template is MakeHuman's ``hm08`` (metadata ``template``): the prior carries the 5,440 hm08
vertices its mesh lacks (helper geometry: tights, skirt, hair cap, eyelash strips, teeth, joint
cubes) through the PCA like the joints, so ``template_vertices(c)`` gives all 19,158 in hm08's order
for every coefficient vector — what MakeHuman's garments and hair bind to — and
``template_body_index`` each mesh vertex's hm08 index.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from morph.config import StrEnum
from morph.errors import ConfigError
from morph.paths import cache_dir
from morph.types import MaterialRegions
from morph.prior import (LinearModel, LinearPrior, ProgressCallback, ShapeSet, build_linear_model,
                         load_prior, no_progress, prior_digest, rich_progress, save_prior)

__all__ = ["BodyPrior", "BodyRig", "cached_prior_path", "build_body_prior"]

#: The thesis had 236 artist-made shapes. Sampling is cheap, and more shapes generalise better:
#: the K=100 PCA's mean error on 50 held-out bodies is 1.80 mm from 236 shapes, 1.54 mm from 500,
#: 1.42 mm from 1000 (whose SVD takes ~10x longer); 500 is the default.
DEFAULT_NUM_SHAPES = 500


class BodyRig(StrEnum):
    """``geometry.rig``: the keys of :data:`morph_body.sampler.RIGS` (member name = value: omegaconf
    writes an Enum field by name, so config.yaml keeps ``rig: anny``)."""

    anny = "anny"
    default = "default"
    game_engine = "game_engine"
    mixamo = "mixamo"
    cmu_mb = "cmu_mb"


@dataclass
class BodyConfig:
    """path: explicit prior file ("" = the cached build); rig: the skeleton and skin weights;
    num_shapes, seed: the sampled dataset; num_components: K; rebuild: rebuild the cached prior
    even if it exists."""

    path: str = ""  # explicit prior file; "" = the cached build of the settings below
    rig: BodyRig = BodyRig.anny  # skeleton and skin weights: anny, default, game_engine, mixamo or cmu_mb (README, Rigs)
    num_shapes: int = DEFAULT_NUM_SHAPES  # bodies sampled from MakeHuman (through anny) to build the prior
    num_components: int = 100  # K: principal components kept (the coefficients optimised)
    seed: int = 0  # seed of the sampled bodies
    rebuild: bool = False  # rebuild the cached prior even if it exists


def cached_prior_path(config: BodyConfig) -> Path:
    """Cache file of the prior these settings build (the key covers sampler and anny versions)."""
    from .sampler import SAMPLER_VERSION, anny_version

    check_rig(config.rig)
    settings = {"sampler_version": SAMPLER_VERSION, "anny": anny_version(), "num_shapes": config.num_shapes,
                "num_components": config.num_components, "seed": config.seed, "rig": config.rig}
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    rig = "" if config.rig == "anny" else f"-{config.rig}"
    name = f"body{rig}-n{config.num_shapes}-k{config.num_components}-s{config.seed}-{key}.safetensors"
    return cache_dir("priors") / name


def check_rig(rig: str) -> None:
    """ConfigError unless ``rig`` is one of the body prior's rigs."""
    from .sampler import RIGS

    if rig not in RIGS:
        raise ConfigError(f"geometry.rig={rig!r} is not a body rig; choose one of {', '.join(RIGS)}")


def build_body_prior(config: BodyConfig, output: Path, progress: ProgressCallback = no_progress) -> LinearModel:
    """Sample, build and write the body prior (the same content digest for the same settings)."""
    if config.num_shapes < 2 or config.num_components < 1:
        raise ConfigError(f"body prior needs num_shapes >= 2 and num_components >= 1, got "
                          f"num_shapes={config.num_shapes}, num_components={config.num_components}")
    check_rig(config.rig)
    shapes = BodyPrior.sample_shapes(config.num_shapes, config.seed, progress=progress, rig=config.rig)
    model = build_linear_model(shapes, num_components=config.num_components, name="body", progress=progress)
    save_prior(output, model)
    return model


class BodyPrior(LinearPrior):
    """Humanoid adults (MakeHuman via anny): quads, UVs, a chosen rig, per-shape skeleton.

    ``rig``, ``rest_pose``, ``humanoid_bones`` (:class:`morph.protocols.HumanoidPrior`) come
    from the prior file's metadata (``LinearPrior``).
    """

    name: ClassVar[str] = "body"
    api_version: ClassVar[int] = 1
    description: ClassVar[str] = ("Adult humanoid bodies from MakeHuman (CC0) via anny: quads, UVs, "
                                  "anny/MPFB2 rigs (anny, game_engine, mixamo, cmu_mb…) with per-shape joints, "
                                  "ARKit expressions")
    prompt_template: ClassVar[str] = "{prompt}, shaved head, wearing a tank top"
    #: ``morph eval``'s default prompt set (prompt, seed): humanoids; the first is Table 5.1's,
    #: the next three are the prompts of the thesis' Fig. 4.9 and 5.6
    eval_prompts: ClassVar[str] = str(Path(__file__).with_name("eval_prompts.csv"))
    Config: ClassVar[type] = BodyConfig

    def material_regions(self) -> MaterialRegions | None:
        """Roughness and metalness per polygon from MPFB2's skin settings and region masks in anny's data
        (:mod:`morph_body.regions`; :class:`morph.protocols.MaterialPrior`); None without anny. Read once."""
        if not hasattr(self, "_material_regions"):
            from .regions import body_material_regions

            self._material_regions = body_material_regions(self.topology)
        return self._material_regions

    def load_model(self, config: BodyConfig) -> tuple[LinearModel, str]:
        if config.path:
            path = Path(config.path).expanduser()
        else:
            path = cached_prior_path(config)
            if config.rebuild or not path.is_file():
                with rich_progress() as progress:
                    build_body_prior(config, path, progress)
        model = load_prior(path)
        return model, prior_digest(path, model)[:16]

    @classmethod
    def sample_shapes(cls, num_shapes: int, seed: int, progress: ProgressCallback = no_progress,
                      rig: str = "anny") -> ShapeSet:
        """The sampled dataset (``morph prior build sampler:body``); imports anny."""
        from .sampler import sample_shapes

        check_rig(rig)
        return sample_shapes(num_shapes, seed, progress, rig=str(rig))
