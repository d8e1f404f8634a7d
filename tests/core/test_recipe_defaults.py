"""The recipe's defaults, pinned as literal numbers against the fully resolved default config.

Each value is written out here (never read back from the code's own constants), with where it
comes from, so that a change to a default is a deliberate edit of this file too.
"""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

#: MVDream's default negative prompt, kept by the thesis (§5.1) and by MVDream-threestudio's
#: prompt_processor.negative_prompt, character for character
MVDREAM_NEGATIVE_PROMPT = (
    "ugly, bad anatomy, blurry, pixelated obscure, unnatural colors, poor lighting, dull, and unclear, "
    "cropped, lowres, low quality, artifacts, duplicate, morbid, mutilated, poorly drawn face, deformed, "
    "dehydrated, bad proportions")

PINNED = {
    # MVDream-threestudio guidance.recon_std_rescale: 0.5 (with recon_loss: true)
    "sds.cfg_rescale": 0.5,
    # thesis §5.1: "256×256 for the remaining iterations" (MVDream-threestudio width [64, 256])
    "schedule.high_resolution": 256,
    "schedule.low_resolution": 64,  # thesis §5.1: 64×64 for the first 500 iterations
    "schedule.low_resolution_steps": 500,
    # thesis §5.1: fov ~ U(15°, 60°), elevation ~ U(0°, 30°) (MVDream-threestudio fovy_range,
    # elevation_range)
    "camera.fov_deg": [15.0, 60.0],
    "camera.elevation_deg": [0.0, 30.0],
    # thesis §5.1: distance = object size × NDC focal × U(1.0, 1.2); the normalised object's
    # longest side is 1, so its radius (the "object size" framed) is 0.5
    "camera.object_radius": 0.5,
    "camera.distance_factor": [1.0, 1.2],
    "camera.num_views": 4,  # thesis §5.1: MVDream on 4 views, "batch size at 4"
    "camera.views_per_group": 4,  # MVDream-threestudio n_view: 4 per object
    # thesis §5.1: albedo and background MLPs have one hidden layer of width 64
    "appearance.hidden": 64,
    # thesis §5.1: 16 levels × 2 features, base resolution 16 (InstantNGP's per-level scale and table)
    "appearance.levels": 16,
    "appearance.features_per_level": 2,
    "appearance.base_resolution": 16,
    "appearance.grid_extent": 1.0,  # morph: the object spans the whole grid (README recipe table)
    "appearance.per_part": True,  # morph: a field per part of a dressed figure (docs/guides/assets.md)
    # back-face culling: the priors' meshes are closed bodies (RENDERING.md; valid for closed meshes)
    "shading.cull_backfaces": True,
    # threestudio's diffuse-with-point-light material: diffuse_prob 0.75, textureless_prob 0.5
    "shading.diffuse_probability": 0.75,
    "shading.textureless_probability": 0.5,
    "shading.soft_shading": True,  # MVDream-threestudio material.soft_shading: true
    # threestudio PromptProcessor: front_threshold 45, back_threshold 45, overhead_threshold 60
    "sds.front_threshold": 45.0,
    "sds.back_threshold": 45.0,
    "sds.overhead_threshold": 60.0,
    # thesis Eq. 3.10 convention, w = 10 (§4.4): the UNet sees diffusers' guidance scale 11
    "sds.cfg_scale": 10.0,
}


@pytest.fixture(scope="module")
def defaults():
    from morph.run import resolve_config

    return resolve_config(None, [])


@pytest.mark.parametrize("key", sorted(PINNED))
def test_the_resolved_default_is_the_literal_value(defaults, key):
    value = OmegaConf.select(defaults, key)
    value = OmegaConf.to_container(value) if OmegaConf.is_config(value) else value
    assert value == PINNED[key] and type(value) is type(PINNED[key]), f"{key} = {value!r}"


def test_the_negative_prompt_is_mvdreams_string(defaults):
    assert defaults.sds.negative_prompt == MVDREAM_NEGATIVE_PROMPT


def test_the_built_albedo_field_has_a_64_wide_hidden_layer(defaults):
    from morph.render import FieldConfig
    from morph.render.field import AlbedoField

    field = AlbedoField(FieldConfig(**{**OmegaConf.to_container(defaults.appearance), "log2_table_size": 8}))
    first, last = field.mlp[0], field.mlp[2]
    assert (first.in_features, first.out_features) == (32, 64)  # 16 levels × 2 features -> 64
    assert (last.in_features, last.out_features) == (64, 3)


def test_the_view_prompt_thresholds_split_the_circle_as_threestudio(defaults):
    from morph.run.prompts import DIRECTIONS, view_direction_index

    azimuth = torch.tensor([0.0, 44.9, 45.1, 134.9, 135.1, 180.0, -44.9, 10.0])
    elevation = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 60.1])
    index = view_direction_index(azimuth, elevation, defaults.sds.front_threshold, defaults.sds.back_threshold,
                                 defaults.sds.overhead_threshold)
    assert [DIRECTIONS[i] for i in index] == ["front", "front", "side", "side", "back", "back", "front", "overhead"]


def test_cfg_scale_10_is_guidance_scale_11_on_the_unet():
    """morph's w = 10 (Eq. 3.10) is ε_u + 11·(ε_c − ε_u): what a `guidance_scale: 11` config sends."""
    from morph.sds.guidance import apply_cfg, cfg_scale_from_guidance_scale

    uncond, cond = torch.zeros(3), torch.ones(3)
    assert torch.equal(apply_cfg(uncond, cond, 10.0), torch.full((3,), 11.0))
    assert cfg_scale_from_guidance_scale(10.0) == 9.0  # a guidance_scale: 10 config is sds.cfg_scale=9
