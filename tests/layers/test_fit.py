"""The layer fitter: MakeHuman's rule (MPFB2's ClothesService) in morph's world, batched, linear, and
differentiable, so that gradients from a layer's pixels reach a prior's coefficients."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morph.errors import TopologyMismatchError
from morph.layers import WORLD_FRAME, Y_UP_DECIMETRES, LayerFit, read_binding

#: a template of 6 vertices in a y-up decimetre file frame (x right, y up, z front)
TEMPLATE_FILE = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 8.0, 0.0], [0.0, -8.0, 0.0],
                          [0.0, 0.0, 1.5], [0.0, 0.0, -1.5]])
BINDING = """basemesh test
name cube
x_scale 0 1 4.0
y_scale 3 2 16.0
z_scale 4 5 3.0
verts 0
0 2 4 0.5 0.25 0.25 0.1 0.2 0.3
1 3 5 0.2 0.3 0.5 -0.4 0.0 1.0
5
"""


@pytest.fixture
def binding(tmp_path):
    path = tmp_path / "cube.mhclo"
    path.write_text(BINDING)
    return read_binding(path)


def _mpfb2_in_file_frame(binding, body_file: np.ndarray) -> np.ndarray:
    """The rule exactly as MPFB2 writes it (abs of the reference differences), in the file's frame."""
    out = []
    sizes = [abs(body_file[s.first, axis] - body_file[s.second, axis]) / s.distance
             for axis, s in enumerate(binding.scales)]
    for (i, j, k), w, d in zip(binding.indices, binding.weights, binding.offsets):
        out.append(w[0] * body_file[i] + w[1] * body_file[j] + w[2] * body_file[k] + d * np.array(sizes))
    return np.array(out)


def test_the_fit_is_mpfb2s_rule_after_the_frame_change(binding):
    rng = np.random.default_rng(0)
    body_file = TEMPLATE_FILE * np.array([1.3, 0.9, 1.1]) + rng.normal(0, 0.05, TEMPLATE_FILE.shape) + [0, 3, 0]
    fit = LayerFit(binding, Y_UP_DECIMETRES.points_to_world(TEMPLATE_FILE), Y_UP_DECIMETRES)
    body_world = torch.as_tensor(Y_UP_DECIMETRES.points_to_world(body_file))[None]
    fitted = fit(body_world)[0].numpy()
    expected = Y_UP_DECIMETRES.points_to_world(_mpfb2_in_file_frame(binding, body_file))
    np.testing.assert_allclose(fitted, expected, atol=1e-12)
    # the frame: decimetres to metres, y-up (+z front) to z-up (−y front)
    np.testing.assert_allclose(Y_UP_DECIMETRES.points_to_world([[1.0, 2.0, 3.0]]), [[0.1, -0.3, 0.2]])
    # the scales grow with the body: 1.3 times as wide -> offsets 1.3 times as long on x
    assert fit.axis_scales(body_world)[0, 0].item() == pytest.approx(abs(body_file[0, 0] - body_file[1, 0]) / 4.0)
    # a single-index line follows its vertex exactly
    np.testing.assert_allclose(fitted[2], body_world[0, 5].numpy(), atol=1e-12)


def test_on_the_template_itself_the_scales_are_one(binding):
    fit = LayerFit(binding, TEMPLATE_FILE, WORLD_FRAME)
    torch.testing.assert_close(fit.axis_scales(torch.as_tensor(TEMPLATE_FILE)[None]),
                               torch.ones(1, 3, dtype=torch.float64))


def test_batched_and_linear_in_the_bodys_vertices(binding):
    fit = LayerFit(binding, TEMPLATE_FILE, WORLD_FRAME)
    generator = torch.Generator().manual_seed(1)
    bodies = torch.as_tensor(TEMPLATE_FILE)[None] * (1 + 0.2 * torch.rand(4, 1, 3, generator=generator,
                                                                           dtype=torch.float64))
    fitted = fit(bodies)
    assert fitted.shape == (4, 3, 3)
    for b in range(4):
        torch.testing.assert_close(fitted[b:b + 1], fit(bodies[b:b + 1]))
    a, c = 0.7, 1.9
    torch.testing.assert_close(fit(a * bodies[:1] + c * bodies[1:2]), a * fitted[:1] + c * fitted[1:2])
    # a translated body carries its layer along (the weights of each point sum to 1)
    shift = torch.tensor([0.3, -1.0, 2.0], dtype=torch.float64)
    torch.testing.assert_close(fit(bodies + shift), fitted + shift)


def test_gradients_reach_a_priors_coefficients(binding):
    """A toy linear prior (mean + coefficients @ basis) -> fit -> a loss on the layer's vertices: the
    analytic gradient equals finite differences, and no coefficient's gradient is lost."""
    generator = torch.Generator().manual_seed(2)
    mean = torch.as_tensor(TEMPLATE_FILE)
    basis = 0.1 * torch.randn(5, 6, 3, generator=generator, dtype=torch.float64)
    target = torch.randn(3, 3, generator=generator, dtype=torch.float64)
    fit = LayerFit(binding, TEMPLATE_FILE, WORLD_FRAME)

    def loss(coefficients):
        body = mean + torch.einsum("bk,knc->bnc", coefficients, basis)
        return ((fit(body) - target) ** 2).sum()

    coefficients = (0.3 * torch.randn(2, 5, generator=generator, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(loss, (coefficients,))
    loss(coefficients).backward()
    assert (coefficients.grad.abs() > 0).all()
    assert fit(mean.float()[None]).dtype == torch.float32  # the fit follows the body's dtype


def test_a_binding_beyond_the_template_or_a_wrong_shape_is_refused(binding):
    with pytest.raises(TopologyMismatchError, match="binds to template vertex 5, but the template has 4"):
        LayerFit(binding, TEMPLATE_FILE[:4], WORLD_FRAME)
    fit = LayerFit(binding, TEMPLATE_FILE, WORLD_FRAME)
    with pytest.raises(TopologyMismatchError, match=r"fits bodies of shape \[B, 6, 3\], got \(6, 3\)"):
        fit(torch.as_tensor(TEMPLATE_FILE))
