"""``GeometricPriorTests``: the conformance suite of geometry plugins.

    from morph.testing import GeometricPriorTests

    class TestMyPrior(GeometricPriorTests):
        plugin = MyPrior
        config_overrides = {"path": "my_prior.safetensors"}

The prior is constructed once per class as ``plugin(plugin.Config(**config_overrides))``.
Checks what users of a prior rely on: class attributes, topology invariants (triangles, quads,
per-corner UVs, UDIM tiles), bounds, differentiable vertices in the world frame (z-up, metres,
front towards −y), the box activation around the mean, and — where the prior has them — the
skeleton and skin weights, the humanoid bone map and rest pose (:class:`morph.protocols.HumanoidPrior`:
known VRM 1.0 names, every required bone mapped, real joints, a hierarchy that agrees),
expression targets, vertex groups and the template vertices. Capabilities a prior lacks are
skipped. Assets that do not stand upright (z-up but wider than tall) set ``upright = False``.
"""

from __future__ import annotations


import pytest
import torch

from ..prior.box import box_activation, z_init
from ..protocols import GeometricPrior
from .contract import PluginContractTests

__all__ = ["GeometricPriorTests"]


def _vertex_normals(vertices: torch.Tensor, triangles: torch.Tensor) -> torch.Tensor:
    """[N, 3] area-weighted unit vertex normals of counter-clockwise triangles."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    face_normals = torch.cross(b - a, c - a, dim=1)
    normals = torch.zeros_like(vertices).index_add_(0, triangles.reshape(-1), face_normals.repeat_interleave(3, 0))
    return normals / normals.norm(dim=1, keepdim=True).clamp_min(1e-12)


class GeometricPriorTests(PluginContractTests):
    """Base class: set ``plugin`` (the class) and optionally ``config_overrides``."""

    upright: bool = True
    batch_size: int = 2

    @pytest.fixture(scope="class")
    @classmethod
    def prior(cls, plugin_config):
        return cls.plugin(plugin_config)

    @pytest.fixture(scope="class")
    @classmethod
    def mean_vertices(cls, prior) -> torch.Tensor:
        with torch.no_grad():
            return prior.vertices(torch.zeros(1, prior.num_coefficients, device=prior.bounds[0].device))[0].cpu()

    def test_satisfies_protocol(self, prior):
        assert isinstance(prior, GeometricPrior)
        assert isinstance(prior.version, str)
        assert isinstance(prior.num_coefficients, int) and prior.num_coefficients > 0

    def test_prompt_template(self, prior):
        assert "{prompt}" in prior.prompt_template
        assert "a knight" in prior.prompt_template.format(prompt="a knight")

    # topology

    def test_triangles(self, prior):
        topo = prior.topology
        assert topo.triangles.dtype == torch.int64 and topo.triangles.ndim == 2 and topo.triangles.shape[1] == 3
        assert topo.num_triangles > 0
        assert int(topo.triangles.min()) >= 0 and int(topo.triangles.max()) < topo.num_vertices
        degenerate = (topo.triangles[:, 0] == topo.triangles[:, 1]) | (topo.triangles[:, 1] == topo.triangles[:, 2]) \
            | (topo.triangles[:, 0] == topo.triangles[:, 2])
        assert not degenerate.any(), f"{int(degenerate.sum())} triangles repeat a vertex"

    def test_polygons(self, prior):
        topo = prior.topology
        sizes = topo.polygon_sizes
        assert sizes.dtype == torch.int64
        assert bool(((sizes == 3) | (sizes == 4)).all()), "polygons must be triangles or quads"
        assert topo.polygon_vertices.numel() == int(sizes.sum())
        assert int(topo.polygon_vertices.min()) >= 0 and int(topo.polygon_vertices.max()) < topo.num_vertices
        used = torch.zeros(topo.num_vertices, dtype=torch.bool)
        used[topo.polygon_vertices] = True
        render_used = torch.zeros(topo.num_vertices, dtype=torch.bool)
        render_used[topo.triangles.reshape(-1)] = True
        assert torch.equal(used, render_used), "render triangles and export polygons must use one vertex set"

    def test_uvs(self, prior):
        topo = prior.topology
        assert topo.uvs.ndim == 2 and topo.uvs.shape[1] == 2 and topo.uvs.dtype == torch.float32
        assert torch.isfinite(topo.uvs).all()
        assert topo.polygon_uvs.numel() == topo.polygon_vertices.numel(), "one UV index per polygon corner"
        for name in ("polygon_uvs", "triangle_uvs"):
            indices = getattr(topo, name)
            assert int(indices.min()) >= 0 and int(indices.max()) < topo.uvs.shape[0], f"{name} out of range"
        assert float(topo.uvs[:, 0].min()) >= 0 and float(topo.uvs[:, 0].max()) <= 10, "UDIM u lies in [0, 10]"
        assert float(topo.uvs[:, 1].min()) >= 0, "UDIM v is non-negative"

    def test_triangles_come_from_their_polygons(self, prior):
        """Each render triangle's (vertex, uv) corners are corners of its source polygon."""
        topo = prior.topology
        sizes = topo.polygon_sizes
        first = torch.cumsum(sizes, 0) - sizes
        slots = first[:, None] + torch.arange(4)  # [P, 4] corner indices, slot 3 invalid for triangles
        valid = torch.arange(4)[None] < sizes[:, None]
        slots = torch.where(valid, slots, first[:, None])
        poly_vertices = topo.polygon_vertices[slots]
        poly_uvs = topo.polygon_uvs[slots]
        owner = topo.triangle_polygon
        assert int(owner.min()) >= 0 and int(owner.max()) < sizes.numel()
        match = (topo.triangles[:, :, None] == poly_vertices[owner][:, None, :]) \
            & (topo.triangle_uvs[:, :, None] == poly_uvs[owner][:, None, :])
        assert bool(match.any(dim=2).all()), "a render triangle has a corner its polygon lacks"
        counts = torch.bincount(owner, minlength=sizes.numel())
        assert torch.equal(counts, sizes - 2), "each polygon splits into (corners − 2) triangles"

    def test_udim_tiles(self, prior):
        """UDIM tiles 1001–1100, and no polygon straddles two tiles (baking is per tile)."""
        topo = prior.topology
        tiles = topo.udim_tiles
        assert tiles and all(1001 <= t <= 1100 for t in tiles)
        sizes = topo.polygon_sizes
        owner = torch.repeat_interleave(torch.arange(sizes.numel()), sizes)  # [C] polygon of each corner
        corner_uv = topo.uvs[topo.polygon_uvs]
        centre = torch.zeros(sizes.numel(), 2).index_add_(0, owner, corner_uv) / sizes[:, None]
        offset = corner_uv - torch.floor(centre)[owner]
        assert bool(((offset >= -1e-4) & (offset <= 1 + 1e-4)).all()), "a polygon spans two UDIM tiles"

    def test_vertex_groups(self, prior):
        for name, indices in prior.topology.vertex_groups.items():
            assert indices.dtype == torch.int64 and indices.numel() > 0, f"group {name!r} is empty"
            assert int(indices.min()) >= 0 and int(indices.max()) < prior.topology.num_vertices, name

    # bounds, vertices and the box activation

    def test_bounds(self, prior):
        lower, upper = prior.bounds
        k = prior.num_coefficients
        assert lower.shape == (k,) and upper.shape == (k,)
        assert lower.dtype == torch.float32 and upper.dtype == torch.float32
        assert bool((lower < 0).all()) and bool((upper > 0).all()), "bounds need a < 0 < b"

    @pytest.mark.parametrize("batch", [1, 2])
    def test_vertices_shape_dtype_finite(self, prior, batch):
        lower, upper = prior.bounds
        generator = torch.Generator().manual_seed(0)
        fraction = torch.rand(batch, prior.num_coefficients, generator=generator).to(lower.device)
        coeffs = lower + (upper - lower) * fraction
        with torch.no_grad():
            vertices = prior.vertices(coeffs)
        assert vertices.shape == (batch, prior.topology.num_vertices, 3)
        assert vertices.dtype == torch.float32
        assert torch.isfinite(vertices).all()

    def test_vertices_differentiable(self, prior):
        """Autograd gradient w.r.t. coefficients matches a central finite difference."""
        lower, upper = prior.bounds
        generator = torch.Generator().manual_seed(1)
        coeffs = (0.3 * (lower + (upper - lower) * torch.rand(prior.num_coefficients, generator=generator)
                         .to(lower.device))).unsqueeze(0).requires_grad_(True)
        weights = torch.randn(prior.topology.num_vertices, 3, generator=generator).to(lower.device)
        loss = (prior.vertices(coeffs) * weights).sum()
        (grad,) = torch.autograd.grad(loss, coeffs)
        assert torch.isfinite(grad).all() and grad.abs().sum() > 0
        direction = torch.randn(prior.num_coefficients, generator=generator).to(lower.device) * (upper - lower)
        step = 1e-3
        with torch.no_grad():  # differences per vertex first: float32 sums of whole shapes are too coarse
            base = prior.vertices(coeffs)
            plus = ((prior.vertices(coeffs + step * direction) - base) * weights).sum()
            minus = ((prior.vertices(coeffs - step * direction) - base) * weights).sum()
        numeric = (plus - minus) / (2 * step)
        analytic = (grad[0] * direction).sum()
        assert torch.isclose(analytic.double(), numeric.double(), rtol=1e-2, atol=1e-4 * float(analytic.abs()) + 1e-6), \
            f"autograd {float(analytic):.6g} vs finite difference {float(numeric):.6g}"

    def test_z_init_gives_the_mean(self, prior, mean_vertices):
        lower, upper = prior.bounds
        coeffs = box_activation(z_init(lower, upper), lower, upper)
        assert float(coeffs.abs().max()) <= 1e-5 * float((upper - lower).max())
        with torch.no_grad():
            start = prior.vertices(coeffs.unsqueeze(0))[0].cpu()
        assert torch.allclose(start, mean_vertices, atol=1e-5)
        model = getattr(prior, "model", None)
        if model is not None and hasattr(model, "mean"):
            assert torch.allclose(mean_vertices, model.mean.float().cpu(), atol=1e-5)

    def test_box_activation_stays_inside_bounds(self, prior):
        lower, upper = prior.bounds
        generator = torch.Generator().manual_seed(2)
        z = torch.cat([torch.randn(8, prior.num_coefficients, generator=generator) * scale
                       for scale in (1.0, 10.0, 1e3, 1e6)]).to(lower.device)
        coeffs = box_activation(z, lower, upper)
        assert bool(((coeffs >= lower) & (coeffs <= upper)).all())

    # world frame

    def test_world_frame(self, prior, mean_vertices):
        """Metres, z-up (height along z for upright assets), outward counter-clockwise triangles
        (the normals of the front-most vertices point −y)."""
        extent = mean_vertices.max(dim=0).values - mean_vertices.min(dim=0).values
        assert float(extent.max()) < 100, f"mean shape spans {extent.tolist()} m: are the units metres?"
        if self.upright:
            assert float(extent[2]) >= float(extent[1]), f"depth (y) {float(extent[1]):.3f} m exceeds " \
                f"height (z) {float(extent[2]):.3f} m: is the prior z-up?"
        normals = _vertex_normals(mean_vertices, prior.topology.triangles.cpu())
        y = mean_vertices[:, 1]
        count = max(3, int(0.005 * y.numel()))
        front = torch.topk(-y, count).indices
        mean_normal = normals[front].mean(dim=0)
        assert float(mean_normal[1]) < -0.3, (f"normals of the front-most vertices point {mean_normal.tolist()}: "
                                              "triangles must be counter-clockwise seen from outside")

    def test_front_faces_minus_y(self, prior, mean_vertices):
        """Where the prior marks its ``nose_tip``, the surface there faces −y (the front)."""
        group = prior.topology.vertex_groups.get("nose_tip")
        if group is None:
            pytest.skip("prior has no 'nose_tip' vertex group to tell its front")
        normals = _vertex_normals(mean_vertices, prior.topology.triangles.cpu())
        nose = normals[group.cpu()].mean(dim=0)
        assert float(nose[1]) < -0.3, f"the nose tip's normal is {nose.tolist()}: the front must face −y"

    # optional capabilities

    def test_skeleton(self, prior, mean_vertices):
        topo = prior.topology
        if not topo.is_rigged:
            pytest.skip("prior is not rigged")
        names, parents = topo.joint_names, topo.joint_parents
        count = len(names)
        assert len(parents) == count and len(set(names)) == count, "joint names must be unique"
        assert all(-1 <= p < count and p != i for i, p in enumerate(parents))
        assert -1 in parents, "the skeleton needs a root (parent −1)"
        for joint in range(count):  # walk to the root: no cycles
            seen, current = set(), joint
            while current != -1:
                assert current not in seen, f"joint {names[joint]!r} is part of a parent cycle"
                seen.add(current)
                current = parents[current]

    def test_skin_weights(self, prior):
        topo = prior.topology
        if not topo.is_rigged:
            pytest.skip("prior is not rigged")
        weights, joints = topo.skin_weights, topo.skin_joints
        assert weights.shape == joints.shape and weights.shape[0] == topo.num_vertices
        assert joints.dtype == torch.int64 and weights.dtype == torch.float32
        assert bool((weights >= 0).all())
        assert torch.allclose(weights.sum(dim=1), torch.ones(topo.num_vertices), atol=1e-4), "rows sum to 1"
        assert int(joints.min()) >= 0 and int(joints.max()) < len(topo.joint_names)

    def test_joints_follow_the_shape(self, prior, mean_vertices):
        from morph.protocols import is_rigged

        if not is_rigged(prior):
            pytest.skip("prior is not rigged")
        lower, upper = prior.bounds
        coeffs = torch.stack([torch.zeros_like(lower), lower, upper])
        with torch.no_grad():
            joints = prior.joints(coeffs).cpu()
        count = len(prior.topology.joint_names)
        assert joints.shape == (3, count, 3) and torch.isfinite(joints).all()
        low, high = mean_vertices.min(dim=0).values, mean_vertices.max(dim=0).values
        margin = 0.1 * (high - low)
        assert bool(((joints[0] >= low - margin) & (joints[0] <= high + margin)).all()), \
            "mean-shape joints lie outside the mesh's bounding box"
        assert float((joints[1] - joints[2]).abs().max()) > 1e-4, "joints do not move with the shape"

    def test_humanoid_bones(self, prior):
        from morph.rigs.humanoid import humanoid_map_problems
        from morph.protocols import HumanoidPrior, is_rigged

        mapping = getattr(prior, "humanoid_bones", None)
        if not is_rigged(prior) or not mapping:
            pytest.skip("prior has no humanoid bone map")
        assert isinstance(prior, HumanoidPrior), "a humanoid prior also names its rig and rest_pose"
        assert prior.rest_pose in ("T", "A"), f"rest_pose is {prior.rest_pose!r}; say 'T' or 'A'"
        topo = prior.topology
        problems = humanoid_map_problems(mapping, topo.joint_names, topo.joint_parents)
        assert not problems, "humanoid_bones: " + "; ".join(problems)

    def test_material_regions(self, prior):
        from morph.protocols import MaterialPrior, material_regions_of
        from morph.types import MaterialRegions

        if not isinstance(prior, MaterialPrior):
            pytest.skip("prior has no material regions (morph's default roughness applies)")
        regions = prior.material_regions()
        if regions is None:
            pytest.skip("the prior's material data are not installed here (morph's default applies)")
        assert isinstance(regions, MaterialRegions), "material_regions() returns a morph.types.MaterialRegions"
        assert material_regions_of(prior) is regions  # one region per source polygon, values in [0, 1]
        assert regions.polygon_region.dtype == torch.int64 and len(set(regions.names)) == len(regions.names)

    def test_expressions(self, prior):
        topo = prior.topology
        if topo.expression_deltas is None and not topo.expression_names:
            pytest.skip("prior has no expression targets")
        deltas = topo.expression_deltas
        assert deltas is not None and deltas.shape == (len(topo.expression_names), topo.num_vertices, 3)
        assert len(set(topo.expression_names)) == len(topo.expression_names) and all(topo.expression_names)
        assert deltas.dtype == torch.float32 and torch.isfinite(deltas).all()

    def test_template_vertices(self, prior):
        """Where a prior gives its whole template (mesh and helper points, ``morph.prior.LinearPrior``): the mesh
        vertices sit at ``template_body_index`` of it, for any coefficients."""
        if not hasattr(prior, "template_vertices"):
            pytest.skip("prior gives no template vertices")
        lower, upper = prior.bounds
        coeffs = torch.stack([lower, upper, torch.zeros_like(lower)])
        with torch.no_grad():
            template, vertices = prior.template_vertices(coeffs), prior.vertices(coeffs)
        assert template.shape == (3, prior.num_template_vertices, 3) and template.dtype == torch.float32
        assert torch.isfinite(template).all()
        index = prior.template_body_index
        assert index.shape == (prior.topology.num_vertices,) and index.dtype == torch.int64
        kept = index >= 0
        torch.testing.assert_close(template[:, index[kept]], vertices[:, kept], rtol=0, atol=1e-6)
