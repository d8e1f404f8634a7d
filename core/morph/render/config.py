"""Configuration of cameras, shading and the appearance field (sections ``camera``, ``shading``, ``appearance``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config.fields import setting

__all__ = ["CameraConfig", "ShadingConfig", "FieldConfig"]


@dataclass
class CameraConfig:
    num_views: int = setting(4, low=1, high=64)  # views rendered per step (4 for MVDream; more is slower)
    # views come in groups of this many (fewer when num_views is smaller), spaced 360 / group
    # degrees apart; each group draws its own start azimuth, fov, elevation and distance, as
    # MVDream-threestudio's batches do (8 views = two objects' 4 views, each 90° apart)
    views_per_group: int = 4
    fov_deg: list[float] = field(default_factory=lambda: [15.0, 60.0])  # vertical field of view range (degrees), one draw per step for all views
    elevation_deg: list[float] = field(default_factory=lambda: [0.0, 30.0])  # camera elevation range (degrees), one draw per step
    distance_factor: list[float] = field(default_factory=lambda: [1.0, 1.2])  # camera distance range as a factor of the framing distance (see object_radius)
    # distance = object_radius · ndc_focal(fov) · factor: the normalised object's longest side
    # is 1, so with radius 0.5 it spans about 1 / factor of the image (as MVDream frames objects)
    object_radius: float = 0.5


@dataclass
class ShadingConfig:
    # MVDream-threestudio's soft_shading: each step draws the diffuse share U(0, 1) and sets
    # ambient = 1 − diffuse; false uses the fixed split below
    soft_shading: bool = True
    ambient: float = 0.3  # fixed split (soft_shading=false, and turntables/previews)
    diffuse: float = 0.7  # fixed diffuse share (soft_shading=false, and turntables/previews)
    # the per-step shading mode, as threestudio's diffuse-with-point-light material (kept by
    # MVDream-threestudio) draws it: with probability 1 − diffuse_probability "albedo" (the albedo
    # alone, unshaded); else with probability textureless_probability "textureless" (shading
    # alone); else "diffuse" (albedo × shading). Defaults 0.75 and 0.5: 25 % albedo, 37.5 %
    # textureless, 37.5 % shaded. diffuse_probability=1.0 is the thesis' reading (§4.3): 50 % / 50 %.
    diffuse_probability: float = 0.75
    textureless_probability: float = 0.5  # of the steps that are not albedo-only (see diffuse_probability)
    random_background_probability: float = 0.5  # probability of a random solid background instead of the learnt one
    # light direction = normalise(camera position / object_radius + N(0, perturb²)), light
    # distance = object_radius · U(light_distance_range): threestudio's light_position_perturb
    # and light_distance_range, in units of its scene radius (morph's camera.object_radius)
    light_position_perturb: float = 1.0
    light_distance_range: list[float] = field(default_factory=lambda: [0.8, 1.5])  # light distance range in units of object_radius (see light_position_perturb)
    cull_backfaces: bool = True  # drop triangles facing away from the camera


@dataclass
class FieldConfig:
    levels: int = 16  # hash-grid levels of the albedo field
    features_per_level: int = 2  # features per hash-grid level
    base_resolution: int = 16  # grid resolution of the coarsest level
    per_level_scale: float = 1.447  # resolution factor between consecutive levels
    log2_table_size: int = 19  # log2 of the hash-table size per level (memory ~ levels * 2^this)
    hidden: int = 64  # hidden width of the fields' MLPs
    # side of the cube the albedo's hash grid spans, in normalised object units (the object's
    # longest side is 1): 1 = the object spans the whole grid; 2 = threestudio's radius-1 box
    # [−1, 1]³ around an object of about unit size (half the texel density)
    grid_extent: float = 1.0
    # bands of the background's spherical-harmonics direction encoding (3 = 9 coefficients, as
    # MVDream-threestudio's neural environment map: dir_encoding_config degree 3)
    background_sh_degree: int = 3
    # let the albedo's gradient w.r.t. the query points move the surface (as tinycudann-based
    # pipelines do); False detaches the points, which also makes the CPU backward faster
    position_gradient: bool = True
    # a dressed run gives the body and each worn layer its own albedo field (hash grid + MLP, each
    # sized as above), so a layer's pixels never paint the skin under it (morph.render.part_field);
    # False: one field for the whole figure. A bare body has one part either way.
    per_part: bool = True
