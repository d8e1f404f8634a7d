"""Lambertian shading and the per-step random conditions."""

from __future__ import annotations

import contextlib

import pytest
import torch

from morph.errors import ConfigError
from morph import kernels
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


def _ks_distance(samples: torch.Tensor, cdf) -> float:
    """Kolmogorov–Smirnov distance between the empirical CDF of ``samples`` and ``cdf``."""
    ordered = samples.double().sort().values
    n = ordered.numel()
    expected = cdf(ordered)
    upper = torch.arange(1, n + 1, dtype=torch.float64) / n - expected
    lower = expected - torch.arange(0, n, dtype=torch.float64) / n
    return float(torch.maximum(upper, lower).max())


#: KS distance an honest sample of 1000 stays below with probability ≈ 0.9999
KS_BOUND = 1.95 / 1000 ** 0.5
RADIUS = 0.5  # camera.object_radius: threestudio's scene radius in morph units


def _draws(config=None, count=1000, seed=0):
    cameras = orbit_cameras([0.0, 90.0, 180.0, 270.0], 10.0, 40.0, 2.0)
    generator = torch.Generator().manual_seed(seed)
    return cameras, [sample_view_conditions(config or ShadingConfig(), cameras, generator, RADIUS)
                     for _ in range(count)]


def test_coins_follow_their_probabilities():
    _, draws = _draws(count=2000)
    random_background = sum(d.background_color is not None for d in draws) / len(draws)
    assert abs(random_background - 0.5) < 0.05
    colors = torch.stack([d.background_color for d in draws if d.background_color is not None])
    assert colors.min() >= 0 and colors.max() <= 1 and colors.std() > 0.2


def test_light_angles_follow_normalise_camera_plus_unit_gaussian():
    """The angle between light and camera directions matches normalise(eye / r + N(0, 1)) (threestudio)."""
    cameras, draws = _draws()
    lights = torch.stack([d.light.position for d in draws])  # [1000, V, 3]
    eye_unit = torch.nn.functional.normalize(cameras.eye_world, dim=-1)
    cosine = (torch.nn.functional.normalize(lights, dim=-1) * eye_unit).sum(-1).clamp(-1, 1)
    angles = torch.rad2deg(torch.acos(cosine))  # [1000, V]
    # the law, sampled independently: along the camera axis |eye| / r + n₁, across it |(n₂, n₃)|
    reference = torch.Generator().manual_seed(123)
    noise = torch.randn(200_000, 3, generator=reference, dtype=torch.float64)
    along = float(cameras.eye_world[0].norm()) / RADIUS + noise[:, 0]
    law = torch.rad2deg(torch.atan2(noise[:, 1:].norm(dim=1), along)).sort().values
    law_cdf = lambda x: torch.searchsorted(law, x, right=True).double() / law.numel()  # noqa: E731
    for view in range(cameras.num_views):
        assert _ks_distance(angles[:, view], law_cdf) < KS_BOUND
    assert 5.0 < float(angles.median()) < 25.0  # clearly not a headlight, clearly from the camera's side


def test_light_distance_is_uniform_in_its_range_and_shared_by_the_views():
    _, draws = _draws()
    distance = torch.stack([d.light.position.norm(dim=-1) for d in draws]) / RADIUS  # [1000, V]
    assert torch.allclose(distance, distance[:, :1].expand_as(distance), atol=1e-5)
    assert distance.min() >= 0.8 - 1e-5 and distance.max() <= 1.5 + 1e-5
    assert _ks_distance(distance[:, 0], lambda x: ((x - 0.8) / 0.7).clamp(0, 1)) < KS_BOUND


def _five_sigma(probability: float, count: int) -> float:
    """Half-width of the 5-sigma band of a binomial frequency (misses with probability < 6e-7)."""
    return 5.0 * (probability * (1.0 - probability) / count) ** 0.5


@pytest.mark.parametrize("config, expected", [
    # MVDream-threestudio's material (threestudio diffuse_prob 0.75, textureless_prob 0.5): the default
    (ShadingConfig(), {"albedo": 0.25, "textureless": 0.375, "diffuse": 0.375}),
    # the thesis' reading (§4.3): half textureless, half shaded, never the albedo alone
    (ShadingConfig(diffuse_probability=1.0), {"albedo": 0.0, "textureless": 0.5, "diffuse": 0.5}),
])
def test_shading_modes_over_1000_steps_follow_the_mix(config, expected):
    count = 1000
    _, draws = _draws(config, count=count, seed=7)
    for mode, probability in expected.items():
        frequency = sum(d.mode == mode for d in draws) / count
        assert abs(frequency - probability) <= _five_sigma(probability, count), (mode, frequency)
    for draw in draws:
        assert draw.textureless == (draw.mode == "textureless")
        if draw.mode == "albedo":  # shading 1: the render is the albedo itself
            assert (draw.light.ambient, draw.light.diffuse) == (1.0, 0.0)


def test_the_shading_mix_is_the_default_and_refuses_non_probabilities():
    assert (ShadingConfig().diffuse_probability, ShadingConfig().textureless_probability) == (0.75, 0.5)
    with pytest.raises(ConfigError, match=r"shading.diffuse_probability=1.5 is not a probability"):
        _draws(ShadingConfig(diffuse_probability=1.5), count=1)


def test_an_albedo_step_renders_the_albedo_unshaded(renderer, small_mesh):
    from morph.render import render_views

    verts, topology = small_mesh
    cameras = orbit_cameras([0.0], 10.0, 40.0, 2.0)
    draws = _draws(count=40)[1]
    albedo_step = next(d for d in draws if d.mode == "albedo")
    color = torch.tensor([0.2, 0.6, 0.9])
    rendered = render_views(verts, topology, cameras, renderer, (32, 32), albedo=color.expand(verts.shape[0], 3),
                            light=camera_lights(cameras, albedo_step.light.ambient, albedo_step.light.diffuse),
                            antialias=False)
    inside = rendered.mask[0, 0]
    assert torch.allclose(rendered.rgb[0][:, inside], color[:, None].expand(3, int(inside.sum())), atol=1e-6)


def test_soft_shading_draws_the_diffuse_share_uniformly_and_ambient_is_the_rest():
    _, draws = _draws(ShadingConfig(diffuse_probability=1.0))  # no albedo-only steps (diffuse 0 there)
    diffuse = torch.tensor([d.light.diffuse for d in draws])
    ambient = torch.tensor([d.light.ambient for d in draws])
    assert torch.allclose(ambient + diffuse, torch.ones(len(draws), dtype=diffuse.dtype))
    assert _ks_distance(diffuse, lambda x: x.clamp(0, 1)) < KS_BOUND
    assert abs(float(diffuse.mean()) - 0.5) < 0.03 and abs(float(diffuse.var()) - 1 / 12) < 0.01


def test_the_fixed_split_stays_available():
    _, draws = _draws(ShadingConfig(soft_shading=False, ambient=0.25, diffuse=0.75, diffuse_probability=1.0),
                      count=20)
    assert {(d.light.ambient, d.light.diffuse) for d in draws} == {(0.25, 0.75)}


def test_a_reversed_light_distance_range_is_refused():
    with pytest.raises(ConfigError, match="light_distance_range"):
        _draws(ShadingConfig(light_distance_range=[1.5, 0.8]), count=1)


def test_draws_do_not_depend_on_the_coins():
    cameras = orbit_cameras([0.0], 10.0, 40.0, 2.0)
    never, always = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    for probability, generator in ((0.0, never), (1.0, always)):
        config = ShadingConfig(diffuse_probability=probability, textureless_probability=probability,
                               random_background_probability=probability)
        sample_view_conditions(config, cameras, generator)
    assert torch.equal(torch.rand(4, generator=never), torch.rand(4, generator=always))


def test_camera_lights_sit_at_the_cameras():
    cameras = orbit_cameras([0.0, 90.0], 0.0, 40.0, 2.0)
    assert torch.equal(camera_lights(cameras).position, cameras.eye_world)


needs_numba = pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")


@needs_numba
def test_compiled_normals_and_shading_match_the_torch_formulas_with_gradients():
    from morph.render.meshes import probe_mesh

    verts, topology = probe_mesh(3, 2)
    verts = verts.requires_grad_(True)
    generator = torch.Generator().manual_seed(0)
    picked = torch.randint(0, verts.shape[0], (500,), generator=generator)
    light = torch.randn(500, 3, generator=generator) * 2
    eye = torch.randn(500, 3, generator=generator) * 2
    weights = torch.randn(verts.shape[0], 3, generator=generator)

    def run():
        normals = vertex_normals(verts, topology.triangles)
        per_view = vertex_normals(torch.stack([verts, verts * 1.5]), topology.triangles)
        points = verts[picked] * 1.1
        shade = lambertian(normals[picked] * 3.0, points, light, eye, 0.25, 0.75)
        loss = (normals * weights).sum() + (per_view[1] * weights).sum() + (shade ** 2).sum()
        return normals, per_view, shade, torch.autograd.grad(loss, verts)[0]

    compiled = run()
    with kernels.torch_formulations():
        reference = run()
    assert (compiled[2] > 0.25).any() and (compiled[2] == 0.25).any()  # lit and unlit fragments
    for ours, theirs, name in zip(compiled, reference, ("normals", "per-view normals", "shading", "d verts")):
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-5 * theirs.abs().max().item()), name


@needs_numba
def test_compiled_normals_and_shading_pass_gradcheck_in_float64():
    from morph.render.meshes import icosphere

    verts, faces = icosphere(1)
    verts = (verts.double() * torch.tensor([1.0, 0.7, 1.3], dtype=torch.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda v: vertex_normals(v, faces), (verts,), eps=1e-6, atol=1e-6)
    generator = torch.Generator().manual_seed(1)
    normals = torch.randn(40, 3, dtype=torch.float64, generator=generator).requires_grad_(True)
    points = torch.randn(40, 3, dtype=torch.float64, generator=generator).requires_grad_(True)
    light = torch.randn(40, 3, dtype=torch.float64, generator=generator) * 3
    eye = torch.randn(40, 3, dtype=torch.float64, generator=generator) * 3
    # the compiled path is the one checked
    assert kernels.implementation("lambertian_shading", normals, points, light, eye, 0.3, 0.7) \
        is kernels.kernel("lambertian_shading").cpu
    assert torch.autograd.gradcheck(lambda n, p: lambertian(n, p, light, eye, 0.3, 0.7), (normals, points),
                                    eps=1e-6, atol=1e-6)


@pytest.mark.parametrize("compiled", [True, False])
def test_per_view_light_and_eye_equal_their_rows_gathered_per_point(compiled):
    # views pass [V, 3] lights and eyes with each fragment's view instead of [P, 3] copies
    if compiled and not kernels.available("cpu"):
        pytest.skip("numba is not installed")
    with contextlib.nullcontext() if compiled else kernels.torch_formulations():
        _per_view_equals_per_point()


def _per_view_equals_per_point():
    generator = torch.Generator().manual_seed(3)
    normals = torch.randn(400, 3, generator=generator).requires_grad_(True)
    points = torch.randn(400, 3, generator=generator).requires_grad_(True)
    light, eye = torch.randn(4, 3, generator=generator) * 3, torch.randn(4, 3, generator=generator) * 3
    view = torch.randint(0, 4, (400,), generator=generator)
    per_view = lambertian(normals, points, light, eye, 0.2, 0.8, view=view)
    per_point = lambertian(normals, points, light[view], eye[view], 0.2, 0.8)
    assert torch.equal(per_view, per_point) and (per_view > 0.2).any() and (per_view == 0.2).any()
    weights = torch.randn(400, 1, generator=generator)
    grads = [torch.autograd.grad((shade * weights).sum(), [normals, points]) for shade in (per_view, per_point)]
    assert all(torch.equal(a, b) for a, b in zip(*grads))
