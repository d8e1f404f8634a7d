"""Renders are exactly invariant to a uniform scale and a translation of the shape.

The object is normalised into the unit cube before it is projected. If that normalisation
passed no gradient, an image loss that asks for a bigger or smaller object would move the
coefficients that scale the shape, the next step's normalisation would hide the change, and
nothing would push back: such coefficients drift to the edge of their box. With the gradient
flowing through the centre and scale, a pure scale or shift of the shape changes no pixel, so
its coefficient receives no gradient from any image loss.
"""

from __future__ import annotations

import torch

from morph.render.cameras import orbit_cameras
from morph.render.field import AlbedoField
from morph.render.meshes import probe_mesh
from morph.render.shading import PointLights
from morph.render.pipeline import render_views

CAMERAS = orbit_cameras([20.0, 110.0, 200.0, 290.0], 15.0, 40.0, 1.6)


def _linear_prior(verts: torch.Tensor):
    """verts(z) = mean·(1 + z0) + z1·shift + z2·deformation: z0 pure scale, z1 pure translation."""
    mean = verts.double()
    shift = torch.tensor([0.3, -0.2, 0.5], dtype=torch.float64).expand_as(mean)
    deformation = torch.stack([mean[:, 0] * mean[:, 2], torch.zeros_like(mean[:, 0]), mean[:, 0] ** 2], dim=1)
    return lambda z: mean * (1 + z[0]) + z[1] * shift + z[2] * deformation


def _image_loss(rendered, seed: int) -> torch.Tensor:
    """An arbitrary image loss: fixed random weights on every rgb and coverage pixel."""
    generator = torch.Generator().manual_seed(seed)
    rgb_weights = torch.randn(rendered.rgb.shape, generator=generator, dtype=torch.float64)
    alpha_weights = torch.randn(rendered.alpha.shape, generator=generator, dtype=torch.float64)
    return (rendered.rgb * rgb_weights).sum() + (rendered.alpha * alpha_weights).sum()


def _gradients(renderer, albedo=None, textureless=False, seed=0) -> torch.Tensor:
    verts, topology = probe_mesh(3, 2)
    prior = _linear_prior(verts)
    # at z2 = 0 the shape is a scaled, shifted mean shape, so z0 and z1 only size and place it
    z = torch.tensor([0.1, 0.05, 0.0], dtype=torch.float64, requires_grad=True)
    light = PointLights(position=CAMERAS.eye_world.double() * 1.3 + 0.2, ambient=0.3, diffuse=0.7)
    rendered = render_views(prior(z), topology, CAMERAS, renderer, (48, 48), albedo=albedo,
                            background=torch.tensor([0.2, 0.5, 0.9], dtype=torch.float64), light=light,
                            textureless=textureless, cull_backfaces=True)
    _image_loss(rendered, seed).backward()
    return z.grad


def test_scale_and_translation_of_the_shape_get_no_gradient_from_an_image_loss(renderer):
    for seed in range(3):
        grad = _gradients(renderer, seed=seed)
        # z2 deforms the shape: it must be steered; z0 (scale) and z1 (shift) change no pixel
        assert grad[2].abs() > 1e-2
        assert grad[0].abs() < 1e-9 * grad[2].abs().clamp(min=1) and grad[1].abs() < 1e-9 * grad[2].abs().clamp(min=1), grad


def test_invariance_holds_with_an_albedo_field_and_textureless_shading(renderer):
    torch.manual_seed(0)
    field = AlbedoField().double()
    for textureless in (False, True):
        grad = _gradients(renderer, albedo=field, textureless=textureless)
        assert grad[2].abs() > 1e-2
        assert grad[0].abs() < 1e-9 * grad[2].abs() and grad[1].abs() < 1e-9 * grad[2].abs(), grad


def test_a_uniformly_scaled_and_shifted_shape_renders_the_same_image(renderer):
    verts, topology = probe_mesh(3, 2)
    one = render_views(verts, topology, CAMERAS, renderer, (48, 48))
    other = render_views(verts * 2.5 + torch.tensor([1.0, -3.0, 0.5]), topology, CAMERAS, renderer, (48, 48))
    assert torch.equal(one.mask, other.mask)
    assert torch.allclose(one.rgb, other.rgb, atol=1e-5) and torch.allclose(one.alpha, other.alpha, atol=1e-5)
