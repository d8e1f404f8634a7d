"""Lambertian shading and the per-step random conditions."""

from __future__ import annotations

import torch

from morph.render import ShadingConfig
from morph.render.cameras import orbit_cameras
from morph.render.meshes import icosphere
from morph.render.shading import camera_lights, lambertian, sample_view_conditions, vertex_normals


def test_lambertian_is_ambient_plus_diffuse_cosine():
    points = torch.zeros(3, 3)
    normals = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    light = torch.tensor([[0.0, 0.0, 5.0]]).expand(3, 3)
    shading = lambertian(normals, points, light, eye=light, ambient=0.3, diffuse=0.7)
    assert torch.allclose(shading[:, 0], torch.tensor([1.0, 0.3 + 0.7 * 2 ** -0.5, 0.3]))


def test_normals_facing_away_from_the_eye_are_turned_around():
    points, normal = torch.zeros(1, 3), torch.tensor([[0.0, 0.0, -1.0]])
    light = torch.tensor([[0.0, 0.0, 5.0]])
    assert torch.allclose(lambertian(normal, points, light, light, 0.3, 0.7), torch.tensor([[1.0]]))


def test_vertex_normals_of_a_sphere_point_outward():
    verts, faces = icosphere(3)
    normals = vertex_normals(verts, faces)
    assert torch.allclose(normals, verts, atol=2e-2)
    batched = vertex_normals(torch.stack([verts, 2 * verts]), faces)
    assert torch.allclose(batched[1], normals, atol=1e-5)


def test_coins_follow_their_probabilities_and_lights_stay_near_the_cameras():
    cameras = orbit_cameras([0.0, 90.0, 180.0, 270.0], 10.0, 40.0, 2.0)
    generator = torch.Generator().manual_seed(0)
    draws = [sample_view_conditions(ShadingConfig(), cameras, generator) for _ in range(2000)]
    textureless = sum(d.textureless for d in draws) / len(draws)
    random_background = sum(d.background_color is not None for d in draws) / len(draws)
    assert abs(textureless - 0.5) < 0.05 and abs(random_background - 0.5) < 0.05
    offsets = torch.stack([d.light.position - cameras.eye_world for d in draws])
    assert abs(offsets.std().item() - ShadingConfig().light_jitter) < 0.02
    colors = torch.stack([d.background_color for d in draws if d.background_color is not None])
    assert colors.min() >= 0 and colors.max() <= 1 and colors.std() > 0.2


def test_draws_do_not_depend_on_the_coins():
    cameras = orbit_cameras([0.0], 10.0, 40.0, 2.0)
    never, always = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    for probability, generator in ((0.0, never), (1.0, always)):
        config = ShadingConfig(textureless_probability=probability, random_background_probability=probability)
        sample_view_conditions(config, cameras, generator)
    assert torch.equal(torch.rand(4, generator=never), torch.rand(4, generator=always))


def test_camera_lights_sit_at_the_cameras():
    cameras = orbit_cameras([0.0, 90.0], 0.0, 40.0, 2.0)
    assert torch.equal(camera_lights(cameras).position, cameras.eye_world)
