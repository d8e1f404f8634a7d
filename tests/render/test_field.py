"""Hash-grid encoding against a plain reference; the albedo and background fields."""

from __future__ import annotations

import contextlib
import math

import pytest
import torch

from morph.errors import ConfigError
from morph.render import FieldConfig
from morph.render.field import AlbedoField, BackgroundField, spherical_harmonics
from morph import kernels
from morph.kernels import hashgrid_encode as hashgrid_cpu
from morph.render.hashgrid import HashGridEncoding


def _reference_encoding(encoding: HashGridEncoding, points: torch.Tensor) -> torch.Tensor:
    """InstantNGP's lookup written out level by level and corner by corner."""
    primes = (1, 2654435761, 805459861)
    features = []
    for level in range(encoding.levels):
        scale = float(encoding.scales[level])
        resolution = int(encoding.resolutions[level])
        position = points.double() * scale + 0.5
        grid = position.floor().long()
        fraction = position - grid
        total = 0
        for corner in range(8):
            bits = [(corner >> axis) & 1 for axis in range(3)]
            c = grid + torch.tensor(bits)
            if resolution ** 3 <= encoding.table_size:
                index = c[:, 0] + resolution * (c[:, 1] + resolution * c[:, 2])
            else:
                index = (c[:, 0] * primes[0] ^ c[:, 1] * primes[1] ^ c[:, 2] * primes[2]) % encoding.table_size
            weight = torch.ones(points.shape[0], dtype=torch.float64)
            for axis in range(3):
                weight = weight * (fraction[:, axis] if bits[axis] else 1 - fraction[:, axis])
            total = total + weight[:, None] * encoding.table[index + encoding.level_offsets[level]].double()
        features.append(total)
    return torch.cat(features, dim=1)


def test_encoding_matches_the_reference_lookup():
    encoding = HashGridEncoding(levels=6, base_resolution=4, per_level_scale=2.0, log2_table_size=10)
    torch.nn.init.normal_(encoding.table, generator=torch.Generator().manual_seed(0))
    assert 0 < encoding.num_dense < encoding.levels  # both index kinds are exercised
    points = torch.rand(200, 3, generator=torch.Generator().manual_seed(0))
    with kernels.torch_formulations():  # the torch formulation (the fused kernels against it: below)
        assert encoding.active_backend(points) == "torch"
        features = encoding(points)
    # float32 positions at scale ~128 leave fractions ~1e-5 off the float64 reference
    assert torch.allclose(features.double(), _reference_encoding(encoding, points), atol=1e-4)


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_fused_cpu_loops_compute_what_the_torch_formulation_computes():
    encoding = HashGridEncoding(levels=8, base_resolution=8, log2_table_size=12)
    torch.nn.init.normal_(encoding.table, generator=torch.Generator().manual_seed(0))
    points = torch.rand(300, 3, generator=torch.Generator().manual_seed(2))
    assert encoding.active_backend(points) == "numba"
    results = []
    for path in (kernels.torch_formulations, contextlib.nullcontext):
        query = points.clone().requires_grad_(True)
        with path():
            features = encoding(query)
            weights = torch.linspace(-1, 1, features.numel()).reshape(features.shape)
            results.append((features, *torch.autograd.grad((features * weights).sum(), [query, encoding.table])))
    for ours, theirs, name in zip(results[1], results[0], ("features", "point gradient", "table gradient")):
        assert torch.allclose(ours, theirs, rtol=1e-4, atol=1e-4 * theirs.abs().max().item()), name


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_fused_cpu_loops_give_bit_identical_results_with_any_thread_count():
    # resume after Ctrl-C must be bit-identical, so threads may change the speed, never a bit
    encoding = HashGridEncoding(levels=7, base_resolution=8, log2_table_size=12, backend="numba")
    torch.nn.init.normal_(encoding.table, generator=torch.Generator().manual_seed(0))
    points = torch.rand(9000, 3, generator=torch.Generator().manual_seed(3))  # > 2 point chunks
    torch_threads = torch.get_num_threads()
    results = []
    try:
        for threads in (1, 2, 3):
            hashgrid_cpu.set_num_threads(threads)
            query = points.clone().requires_grad_(True)
            features = encoding(query)
            weights = torch.linspace(-1, 1, features.numel()).reshape(features.shape)
            results.append((features, *torch.autograd.grad((features * weights).sum(), [query, encoding.table])))
            # numba's OpenMP layer once reset torch's thread count behind its back: never again
            assert torch.get_num_threads() == torch_threads
    finally:
        hashgrid_cpu.set_num_threads(None)
    for other in results[1:]:
        assert all(torch.equal(a, b) for a, b in zip(results[0], other))
    assert results[0][2].abs().sum() > 0 and results[0][1].abs().sum() > 0


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_reused_gradient_buffers_never_clobber_a_gradient_still_held():
    # the table gradient and the Jacobian live in buffers reused across steps: a gradient still
    # held (accumulation without zero_grad, a kept reference) must survive the next backward, and
    # a reused buffer must start from zero again
    encoding = HashGridEncoding(levels=6, base_resolution=8, log2_table_size=12, backend="numba")
    torch.nn.init.normal_(encoding.table, generator=torch.Generator().manual_seed(0))
    generator = torch.Generator().manual_seed(4)
    first, second = torch.rand(2000, 3, generator=generator), torch.rand(2500, 3, generator=generator)

    def backward(points: torch.Tensor) -> torch.Tensor:
        query = points.clone().requires_grad_(True)
        features = encoding(query)
        (features * torch.linspace(-1, 1, features.numel()).reshape(features.shape)).sum().backward()
        return query.grad

    point_grad = backward(first)
    alone = encoding.table.grad.clone()
    held = encoding.table.grad  # dropped from the parameter but still referenced
    encoding.table.grad = None
    backward(second)
    assert torch.equal(held, alone)  # its buffer was not handed out again
    other = encoding.table.grad.clone()
    encoding.table.grad = None
    del held
    assert torch.equal(backward(first), point_grad)  # the Jacobian buffer, reused, is rewritten whole
    assert torch.equal(encoding.table.grad, alone)  # the table buffer, reused, was zeroed first
    backward(second)  # accumulating (no zero_grad) into the gradient held by the parameter
    assert torch.equal(encoding.table.grad, alone + other)
    assert alone.abs().sum() > 0 and other.abs().sum() > 0 and not torch.equal(alone, other)


def test_unknown_or_unavailable_backends_are_config_errors():
    with pytest.raises(ConfigError, match="auto, torch, numba or triton"):
        HashGridEncoding(backend="cuda")


def test_position_gradient_can_be_switched_off():
    points = (torch.rand(20, 3) - 0.5).requires_grad_(True)
    AlbedoField(FieldConfig(log2_table_size=10, position_gradient=False))(points).sum().backward()
    assert points.grad is None


def test_thesis_defaults_give_32_features():
    encoding = AlbedoField(FieldConfig()).encoding
    hashed = encoding.levels - encoding.num_dense
    dense_rows = sum(int(r) ** 3 for r in encoding.resolutions[: encoding.num_dense])
    assert encoding.output_dim == 32 and encoding.table.shape == (hashed * 2 ** 19 + dense_rows, 2)
    assert encoding.num_dense == 5  # resolutions 16 … 72 fit 2^19 entries densely
    assert float(encoding.scales[-1] + 1) == pytest.approx(16 * 1.447 ** 15, rel=1e-5)


def test_encoding_gradients_match_finite_differences():
    encoding = HashGridEncoding(levels=3, base_resolution=4, per_level_scale=2.0, log2_table_size=8).double()
    torch.nn.init.normal_(encoding.table)
    points = (torch.rand(5, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 0.8 + 0.1)
    points.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p, t: encoding._encode(p), (points, encoding.table), eps=1e-6, atol=1e-5)


def test_large_point_sets_without_gradient_go_in_chunks_with_the_same_result():
    encoding = HashGridEncoding(levels=4, log2_table_size=12, chunk=64)
    torch.nn.init.normal_(encoding.table)
    points = torch.rand(300, 3)
    with torch.no_grad():
        chunked = encoding(points)
    assert torch.allclose(chunked, encoding(points))


def test_albedo_field_gives_rgb_and_separates_parameter_groups():
    field = AlbedoField(FieldConfig(log2_table_size=12))
    rgb = field(torch.rand(50, 3) - 0.5)
    assert rgb.shape == (50, 3) and (rgb > 0).all() and (rgb < 1).all()
    groups = field.parameter_groups()
    assert [g["name"] for g in groups] == ["encoding", "mlp"]
    grouped = [id(p) for g in groups for p in g["params"]]
    assert sorted(grouped) == sorted(id(p) for p in field.parameters()) and len(set(grouped)) == len(grouped)


def test_albedo_field_learns_a_colour_pattern():
    field = AlbedoField(FieldConfig(levels=8, log2_table_size=12))
    optimizer = torch.optim.Adam([{"params": g["params"], "lr": lr}
                                  for g, lr in zip(field.parameter_groups(), (0.01, 0.01))])
    points = torch.rand(500, 3, generator=torch.Generator().manual_seed(0)) - 0.5
    target = torch.stack([points[:, 0] > 0, points[:, 1] > 0, points[:, 2] > 0], dim=1).float()
    for _ in range(40):
        loss = ((field(points) - target) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss < 0.05


def test_spherical_harmonics_are_orthonormal():
    count = 20000
    index = torch.arange(count, dtype=torch.float64) + 0.5
    z = 1 - 2 * index / count
    phi = math.pi * (1 + 5 ** 0.5) * index  # a Fibonacci sphere: near-uniform directions
    directions = torch.stack([(1 - z * z).sqrt() * phi.cos(), (1 - z * z).sqrt() * phi.sin(), z], dim=1)
    basis = spherical_harmonics(directions, 4)
    gram = basis.T @ basis * (4 * math.pi / count)
    assert torch.allclose(gram, torch.eye(16, dtype=torch.float64), atol=1e-3)


def test_background_field_maps_directions_to_rgb_and_checks_its_degree():
    background = BackgroundField(FieldConfig())
    rgb = background(torch.randn(10, 3))
    assert rgb.shape == (10, 3) and (rgb > 0).all() and (rgb < 1).all()
    assert [g["name"] for g in background.parameter_groups()] == ["mlp"]
    with pytest.raises(ConfigError, match="background_sh_degree"):
        BackgroundField(FieldConfig(background_sh_degree=6))


def test_bad_hash_grid_settings_name_the_value():
    with pytest.raises(ConfigError, match="log2_table_size"):
        HashGridEncoding(log2_table_size=40)


def test_background_encodes_three_sh_bands_by_default():
    # MVDream-threestudio's neural environment map: SphericalHarmonics of degree 3 = 9 coefficients
    assert FieldConfig().background_sh_degree == 3
    assert BackgroundField(FieldConfig()).mlp[0].in_features == 9


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_nan_points_read_the_corner_row_not_an_arbitrary_address():
    encoding = HashGridEncoding(log2_table_size=12)  # dense and hashed levels
    with torch.no_grad():
        encoding.table.normal_()
    nan, origin = torch.full((4, 3), float("nan")), torch.zeros(4, 3)
    assert torch.equal(encoding(nan), encoding(origin))  # the guarded kernel reads level rows at 0


@pytest.mark.skipif(not kernels.available("cpu"), reason="numba is not installed")
def test_the_table_gradient_comes_with_an_exact_finiteness_certificate():
    # the step's finiteness check trusts the kernel's word instead of summing the 50 MB table
    # gradient again: it must be right for NaN, inf and overflowing sums, and void once changed
    encoding = HashGridEncoding(levels=6, base_resolution=8, log2_table_size=12)

    def certified_finite(grad: torch.Tensor) -> bool | None:
        assert grad is encoding.table.grad
        return encoding.gradient_finiteness().get(encoding.table)

    points = torch.full((3000, 3), 0.5)  # every point in the same voxels: the sums pile up

    def table_gradient(scale: float, poison: float | None = None) -> torch.Tensor:
        encoding.table.grad = None
        features = encoding(points)
        weights = torch.full_like(features, scale)
        if poison is not None:
            weights[7, 3] = poison
        (features * weights).sum().backward()
        return encoding.table.grad

    grad = table_gradient(1.0)
    assert certified_finite(grad) is True and torch.isfinite(grad).all()
    for poison in (float("nan"), float("inf")):
        assert certified_finite(table_gradient(1.0, poison)) is False
    huge = table_gradient(3e35)  # finite inputs whose sums overflow float32
    assert not torch.isfinite(huge).all() and certified_finite(huge) is False
    big = table_gradient(1e34)  # past the bound, still finite: checked row by row
    assert torch.isfinite(big).all() and certified_finite(big) is True
    grad = table_gradient(1.0)
    grad.mul_(2.0)  # changed in place: the certificate no longer covers it
    assert certified_finite(grad) is None
    encoding.table.grad = grad.clone()  # another tensor: not covered either
    assert certified_finite(encoding.table.grad) is None
    with kernels.torch_formulations():  # the torch formulation says nothing: the caller sums
        assert certified_finite(table_gradient(1.0)) is None


def test_grid_extent_2_spans_threestudios_box_at_half_the_texel_density():
    """appearance.grid_extent=2: the field at p is the unit-extent field at p / 2 (same weights)."""
    from morph.errors import ConfigError

    torch.manual_seed(0)
    unit = AlbedoField(FieldConfig(levels=4, log2_table_size=10))
    with torch.no_grad():  # the initial table is near zero: randomise it so that positions matter
        for parameter in unit.parameters():
            parameter.uniform_(-1.0, 1.0)
    wide = AlbedoField(FieldConfig(levels=4, log2_table_size=10, grid_extent=2.0))
    wide.load_state_dict(unit.state_dict())
    points = torch.rand(64, 3) - 0.5
    assert torch.allclose(wide(points), unit(points / 2), atol=1e-6)
    assert not torch.allclose(wide(points), unit(points), atol=1e-3)
    with pytest.raises(ConfigError, match="appearance.grid_extent=0.5 must be >= 1"):
        AlbedoField(FieldConfig(grid_extent=0.5))
