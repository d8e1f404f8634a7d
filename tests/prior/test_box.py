"""The box activation (thesis Eqs. 4.9–4.10) and its no-clip ablation."""

from __future__ import annotations

import torch

from morph.prior import box_activation, box_inverse, z_init

LOWER = torch.tensor([-62.93, -0.0818, -3.0, -1e-3])
UPPER = torch.tensor([58.86, 0.0698, 0.5, 2e-3])


def test_any_z_stays_inside_the_box():
    z = torch.cat([torch.randn(256, 4) * scale for scale in (1e-2, 1.0, 30.0, 1e4, 1e30)])
    z = torch.cat([z, torch.full((1, 4), float("inf")), torch.full((1, 4), -float("inf"))])
    coeffs = box_activation(z, LOWER, UPPER)
    assert bool(((coeffs >= LOWER) & (coeffs <= UPPER)).all())
    assert torch.equal(box_activation(torch.full((4,), 1e4), LOWER, UPPER), UPPER)  # saturates onto b exactly
    assert torch.equal(box_activation(torch.full((4,), -1e4), LOWER, UPPER), LOWER)


def test_z_init_gives_zero_coefficients():
    coeffs = box_activation(z_init(LOWER, UPPER), LOWER, UPPER)
    assert torch.allclose(coeffs, torch.zeros(4), atol=1e-5 * float((UPPER - LOWER).max()))


def test_inverse_round_trip_and_gradient():
    coeffs = torch.stack([LOWER * 0.5, UPPER * 0.25])
    z = box_inverse(coeffs, LOWER, UPPER).requires_grad_(True)
    out = box_activation(z, LOWER, UPPER)
    assert torch.allclose(out, coeffs, atol=1e-5)
    out.sum().backward()
    expected = (UPPER - LOWER) * torch.sigmoid(z.detach()) * (1 - torch.sigmoid(z.detach()))
    assert torch.allclose(z.grad, expected, rtol=1e-4)


def test_no_clip_ablation_is_the_identity():
    z = torch.randn(3, 4) * 100
    assert torch.equal(box_activation(z, LOWER, UPPER, clip=False), z)
    assert torch.equal(z_init(LOWER, UPPER, clip=False), torch.zeros(4))
