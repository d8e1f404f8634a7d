"""A dressed prior: a body and the layers it wears (clothes, shoes, a hat, hair, brows, lashes…) as ONE mesh.

:class:`DressedPrior` wraps a geometry plugin's prior and keeps its interface (vertices, topology,
joints, bounds, rig, material regions, expressions…), so the whole pipeline — render, SDS, the
albedo field, baking, every exporter — dresses without knowing it:

* vertices: the body's N vertices, then each layer's M_l vertices in wear order, every layer fitted
  to the body's template (:class:`~morph.layers.fit.LayerFit`) on the same coefficients, so the
  gradients from a layer's pixels reach them.
* polygons: the body's, less those a layer hides (MPFB2's rule, below), then each layer's.
* UVs: each layer's own UVs moved into its own UDIM tile, after the prior's highest tile, in wear
  order; ``topology.tile_names`` names each tile's part (the prior's name for its own tiles,
  the asset's for a layer's), which the exporters write as one named mesh each.
* clearance: a garment, shoes, a hat or hair is lifted ``clearance`` off the visible skin under it
  (:mod:`.clearance`), so the ring of skin MPFB2's rule keeps at a cuff or collar never shows
  through the cloth; with it the layer is piecewise linear in the body's vertices, not linear.
* tuck: then the visible skin under such a layer is pushed ``clearance`` below the cloth over it
  (:mod:`.tuck`, ``tuck_skin``), where a body in the far corners of the box grows outside the cloth;
  the covered skin is hidden, so the dent does not show. The bare body is never moved.
* skin: each layer vertex's weights from the body vertices it is bound to (:mod:`.skin`).
* expressions: a layer follows an expression through the fit's linear part,
  ``delta_layer = fit(t + d) − fit(t)`` on the template ``t`` (helper vertices take the delta of
  their nearest body vertex), so brows and lashes move with the brows and lids.
* vertex groups: the body's, and ``layer.<asset>`` for each layer's vertices.

Hidden body parts. MPFB2 (``ClothesService.update_delete_group`` and ``_conservative_mask``) puts
a layer's ``delete_verts`` in a "Delete" vertex group, less every vertex of a face that also has a
vertex outside the list, and hides that group with an inverted Mask modifier, which drops every
face that uses a hidden vertex. So a body polygon is dropped when one of its vertices has all its
polygons inside the layer's list; the vertices themselves stay (indices, groups, expression deltas
and skin stay valid), unused. ``delete_hidden=False`` keeps every body polygon (what is drawn and
optimised); :meth:`DressedPrior.with_hidden_body` is the export view ``export.hidden_body=keep`` writes.

The template: a prior whose layers bind to helper geometry (MakeHuman's tights, skirt, hair cap,
lash strips) gives ``template_vertices(coeffs) -> [B, T, 3]``, ``num_template_vertices`` and
``template_body_index`` ([N] template index of each body vertex); without them the template is
the body itself (T = N, identity index), which serves every layer bound to the skin only.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from ..errors import TopologyMismatchError
from ..protocols import is_rigged, material_regions_of
from ..render.shading import vertex_normals
from ..types import MaterialRegions, MeshTopology
from .binding import Binding
from .clearance import SkinClearance, ring_pool
from .fit import BindingFrame, LayerFit, Y_UP_DECIMETRES
from .material import layer_surface
from .mesh import read_layer_mesh
from .skin import layer_skin, nearest_body_vertex
from .tuck import SkinTuck

__all__ = ["DressedPrior", "hidden_polygons", "CLEARANCE_RINGS", "TUCK_RINGS"]

#: polygon rings around a layer vertex's bound body vertices that its skin clearance looks at (MakeHuman's
#: 1-2 cm edges: the 2.5 cm a push reaches to the side)
CLEARANCE_RINGS = 3
#: polygon rings around a layer vertex's bound body vertices whose skin it may tuck under it (:mod:`.tuck`): loose
#: cloth (a jacket over the belly) hangs 4-5 cm off the skin and is bound to skin as far to the side, which three
#: rings of MakeHuman's 1-2 cm edges do not reach; a hand beside the hip is dozens of rings away (through the arm)
TUCK_RINGS = 5
#: candidate layer vertices per tucked skin vertex (half the lift's 16: the gathers are most of the tuck's time, and
#: dress check on --full was no worse on the four suits tried: worst shares equal, means within ±0.08 %)
TUCK_NEIGHBOURS = 8


def hidden_polygons(polygon_sizes: np.ndarray, polygon_vertices: np.ndarray, hidden: np.ndarray,
                    num_vertices: int) -> np.ndarray:
    """[P] bool: the polygons MPFB2 hides for one layer's hidden vertices (module doc).

    ``hidden``: body vertex indices of the layer's ``delete_verts``. A vertex is masked when every
    polygon it belongs to has all its corners in ``hidden`` (``_conservative_mask``); a polygon is
    dropped when it uses a masked vertex (Blender's Mask modifier)."""
    sizes = np.asarray(polygon_sizes, np.int64)
    corners = np.asarray(polygon_vertices, np.int64)
    polygon_of_corner = np.repeat(np.arange(len(sizes)), sizes)
    listed = np.zeros(num_vertices, dtype=bool)
    listed[np.asarray(hidden, np.int64)] = True
    # a polygon all of whose corners are listed
    inside = np.ones(len(sizes), dtype=bool)
    np.logical_and.at(inside, polygon_of_corner, listed[corners])
    # a listed vertex is unmasked by any polygon of its that is not inside
    masked = listed.copy()
    masked[corners[~inside[polygon_of_corner]]] = False
    dropped = np.zeros(len(sizes), dtype=bool)
    np.logical_or.at(dropped, polygon_of_corner, masked[corners])
    return dropped


def _fan(sizes: np.ndarray, corners: np.ndarray, uv_corners: np.ndarray, polygon_offset: int):
    """Render triangles of polygons (fan split at each polygon's first corner, as the priors do)."""
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    triangles, triangle_uvs, triangle_polygon = [], [], []
    for fan in range(1, int(sizes.max(initial=3)) - 1):
        has = sizes > fan + 1
        first, second, third = starts[has], starts[has] + fan, starts[has] + fan + 1
        triangles.append(np.stack([corners[first], corners[second], corners[third]], axis=1))
        triangle_uvs.append(np.stack([uv_corners[first], uv_corners[second], uv_corners[third]], axis=1))
        triangle_polygon.append(np.flatnonzero(has) + polygon_offset)
    order = np.argsort(np.concatenate(triangle_polygon), kind="stable")  # triangles of a polygon stay together
    return (np.concatenate(triangles)[order], np.concatenate(triangle_uvs)[order],
            np.concatenate(triangle_polygon)[order])


def _tile_offset(tile: int) -> tuple[int, int]:
    return (tile - 1001) % 10, (tile - 1001) // 10


class DressedPrior:
    """``prior`` wearing ``bindings`` (module doc): the same prior interface over one merged mesh.

    Args:
        prior: the geometry plugin's prior (rigged or not).
        bindings: the layers' bindings (:func:`morph.layers.read_binding`), in wear order; each
            layer's mesh is its ``obj_file``; a layer is named after its file (``shoes01.mhclo`` -> ``shoes01``).
        frame: the binding files' frame (MakeHuman's y-up decimetres by default).
        delete_hidden: drop the body polygons the layers hide (True, MPFB2's behaviour).
        clearances: per layer, how far (world units: metres on the body) to lift it off the visible skin
            under it (:mod:`.clearance`); 0 leaves a layer as its binding puts it; None: 0 for every layer.
        tuck_skin: also push the visible skin under each lifted layer that far below the cloth (:mod:`.tuck`);
            False (the default here; ``geometry.tuck_skin`` is true) leaves the body rows the bare body's.

    Attributes beyond the prior's: ``wear`` (the layer names), ``inner`` (the wrapped prior),
    ``layer_fits`` (one :class:`LayerFit` per layer), ``clearances`` (one :class:`~.clearance.SkinClearance` or
    None per layer), ``skin_tuck`` (one :class:`~.tuck.SkinTuck` for the lifted layers together, or None),
    ``num_body_vertices``.
    """

    def __init__(self, prior: Any, bindings: Sequence[Binding], frame: BindingFrame = Y_UP_DECIMETRES,
                 delete_hidden: bool = True, clearances: Sequence[float] | None = None,
                 tuck_skin: bool = False) -> None:
        self.inner = prior
        self.wear = tuple(binding.path.stem for binding in bindings)
        if len(set(self.wear)) != len(self.wear):
            raise TopologyMismatchError(f"a layer is worn twice: {list(self.wear)}")
        self.delete_hidden = bool(delete_hidden)
        body = prior.topology
        self.num_body_vertices = int(body.num_vertices)
        zero = torch.zeros(1, int(prior.num_coefficients), device=prior.bounds[0].device)
        with torch.no_grad():
            template = self._template(zero)[0].detach().cpu().double()
        self._template_body_index = self._body_index(template.shape[0])
        # the body's rows of the template (every body vertex on it): vertices() gathers them instead of
        # evaluating the shape twice (the template alone costs ~2.5x the body's vertices on the body prior)
        self._body_rows = torch.as_tensor(self._template_body_index) if (self._template_body_index >= 0).all() else None
        self._template_to_body = nearest_body_vertex(template.numpy(), self._template_body_index)
        self.layer_fits = [LayerFit(binding, template, frame) for binding in bindings]
        meshes = [read_layer_mesh(binding) for binding in bindings]
        self.topology = self._merge(body, bindings, meshes, template)
        self._regions = self._merge_regions(bindings, meshes)
        for fit in self.layer_fits:  # the steps run in float32: no per-step conversion of the fits' buffers
            fit.to(torch.float32)
        self.clearances, self.skin_tuck = self._clearances(template, bindings, clearances, bool(tuck_skin))
        self.to(prior.bounds[0].device)  # the index buffers built here on the CPU go where the prior is

    def _clearances(self, template: torch.Tensor, bindings: Sequence[Binding],
                    clearances: Sequence[float] | None, tuck_skin: bool) -> tuple[list, SkinTuck | None]:
        """(one :class:`SkinClearance` or None per layer, one :class:`SkinTuck` for every lifted layer together or
        None), their candidates chosen on the mean template. One tuck for all layers: a skin vertex under two (a
        suit's trousers in a shoe) takes the deepest push, and the step runs its few dozen small ops once."""
        values = [0.0] * len(self.wear) if clearances is None else [float(value) for value in clearances]
        if len(values) != len(self.wear):
            raise TopologyMismatchError(f"{len(values)} clearances for {len(self.wear)} layers {list(self.wear)}")
        n = self.num_body_vertices
        triangles = self.topology.triangles
        skin_triangles = triangles[(triangles < n).all(dim=1)]  # the visible body's: the kept polygons'
        body_rest = template[torch.as_tensor(self._template_body_index)].float()
        body = self.inner.topology
        sizes, corners = body.polygon_sizes.cpu().numpy(), body.polygon_vertices.cpu().numpy()
        made, offset, tucked = [], n, []  # tucked: (layer, rest, own triangles, pool, clearance)
        for index, (fit, binding, value) in enumerate(zip(self.layer_fits, bindings, values)):
            start, offset = offset, offset + fit.num_vertices
            if value <= 0:
                made.append(None)
                continue
            with torch.no_grad():
                layer_rest = fit(template[None].float())[0]
            # the skin under a layer vertex: around the body vertices its binding names (a helper's nearest skin)
            pool = ring_pool(self._template_to_body[binding.indices], sizes, corners, n, CLEARANCE_RINGS)
            made.append(SkinClearance(layer_rest, body_rest, skin_triangles, value, pool=pool))
            if tuck_skin:
                own = triangles[((triangles >= start) & (triangles < offset)).all(dim=1)] - start
                pool = ring_pool(self._template_to_body[binding.indices], sizes, corners, n, TUCK_RINGS)
                tucked.append((index, layer_rest, own, pool, value))
        self._tucked_layers = [item[0] for item in tucked]
        if not tucked:
            return made, None
        starts = np.cumsum([0] + [len(item[1]) for item in tucked])
        width = max(int(item[3].shape[1]) for item in tucked)
        pools = [torch.nn.functional.pad(item[3], (0, width - int(item[3].shape[1])), value=-1) for item in tucked]
        depth = torch.cat([torch.full((len(item[1]),), item[4], dtype=torch.float64) for item in tucked])
        tuck = SkinTuck(torch.cat([item[1] for item in tucked]), body_rest, skin_triangles,
                        torch.cat([item[2] + int(first) for item, first in zip(tucked, starts)]), torch.cat(pools),
                        depth, neighbours=TUCK_NEIGHBOURS)
        return made, tuck

    # ---- the template (LinearPrior.template_vertices / template_body_index; the body itself without them) ----
    def _template(self, coeffs: torch.Tensor) -> torch.Tensor:
        template_vertices = getattr(self.inner, "template_vertices", None)
        return template_vertices(coeffs) if callable(template_vertices) else self.inner.vertices(coeffs)

    def _body_index(self, num_template: int) -> np.ndarray:
        index = getattr(self.inner, "template_body_index", None)
        if index is None:
            return np.arange(self.num_body_vertices, dtype=np.int64)
        index = np.asarray(index.cpu() if isinstance(index, torch.Tensor) else index, np.int64)
        if index.shape != (self.num_body_vertices,) or index.max(initial=-1) >= num_template:
            raise TopologyMismatchError(f"prior {self.name!r}: template_body_index must give each of the "
                                        f"{self.num_body_vertices} body vertices a template vertex < {num_template}")
        return index

    # ---- the prior interface ----
    @property
    def name(self) -> str:
        return self.inner.name

    @property
    def prompt_template(self) -> str:
        """``{prompt}``: a bare prior's template describes what its mesh cannot show (the body's "shaved head,
        wearing a tank top"); dressed, the layers are the hair and the clothes (run.prompt_template adds words)."""
        return "{prompt}"

    @property
    def is_rigged(self) -> bool:
        return is_rigged(self.inner)

    @property
    def num_layer_vertices(self) -> int:
        return sum(fit.num_vertices for fit in self.layer_fits)

    def vertices(self, coeffs: torch.Tensor) -> torch.Tensor:
        """coeffs [B, K] -> [B, N + ΣM, 3] world: the body's vertices, then each layer fitted to the template."""
        if hasattr(self.inner, "template_vertices") and self._body_rows is not None:
            template = self._template(coeffs)  # the template holds the body's rows: one evaluation of the shape
            body = template[:, self._body_rows]
        else:
            body = self.inner.vertices(coeffs)
            template = self._template(coeffs) if hasattr(self.inner, "template_vertices") else body
        layers, normals = [], None
        for fit, clearance in zip(self.layer_fits, self.clearances):
            layer = fit(template).to(body.dtype)
            if clearance is not None:  # every clearance keeps off the same visible skin: its normals once
                normals = vertex_normals(body, clearance.triangles) if normals is None else normals
                layer = clearance(body, layer, normals)
            layers.append(layer)
        if self.skin_tuck is not None:  # the skin under every lifted layer at once; the lifts' skin normals gate it
            normals = vertex_normals(body, self.skin_tuck.triangles) if normals is None else normals
            body = self.skin_tuck(body, torch.cat([layers[index] for index in self._tucked_layers], dim=1), normals)
        return torch.cat([body, *layers], dim=1)

    def joints(self, coeffs: torch.Tensor) -> torch.Tensor:
        return self.inner.joints(coeffs)

    def material_regions(self) -> MaterialRegions:
        """The body's regions on its kept polygons, then one region per layer (:mod:`.material`)."""
        return self._regions

    def to(self, device) -> "DressedPrior":
        moved = self.inner.to(device)
        self.inner = moved if moved is not None else self.inner
        for fit in self.layer_fits:
            fit.to(device)
        for module in (*self.clearances, self.skin_tuck):
            if module is not None:
                module.to(device)
        if self._body_rows is not None:
            self._body_rows = self._body_rows.to(device)
        return self

    def __getattr__(self, name: str) -> Any:
        # everything else (bounds, num_coefficients, version, rig, humanoid_bones, config…) is the prior's; not its
        # ``model`` (a LinearModel's mean and basis are the bare body's, not this mesh's) nor its template
        if name.startswith("__") or name in ("inner", "model") or name.startswith("template_") \
                or name == "num_template_vertices":
            raise AttributeError(f"{type(self).__name__} has no {name!r} (the body's is .inner.{name})")
        return getattr(self.inner, name)

    # ---- building the merged topology ----
    def _hidden_body_vertices(self, binding: Binding) -> np.ndarray:
        template_to_body = np.full(int(self._template_to_body.shape[0]), -1, dtype=np.int64)
        template_to_body[self._template_body_index] = np.arange(self.num_body_vertices)
        listed = binding.delete_vertices[binding.delete_vertices < len(template_to_body)]
        body = template_to_body[listed]
        return body[body >= 0]

    def _kept_polygons(self, body: MeshTopology, bindings: Sequence[Binding]) -> np.ndarray:
        sizes, corners = body.polygon_sizes.cpu().numpy(), body.polygon_vertices.cpu().numpy()
        dropped = np.zeros(len(sizes), dtype=bool)
        for binding in bindings:  # MPFB2 masks each asset's list on its own, into one delete group
            dropped |= hidden_polygons(sizes, corners, self._hidden_body_vertices(binding), self.num_body_vertices)
        self._hidden_by_rule = dropped  # what the rule hides, drawn or not (the export views need it)
        return ~dropped if self.delete_hidden else np.ones(len(sizes), dtype=bool)

    def with_hidden_body(self) -> "DressedPrior":
        """This prior with every body polygon (``export.hidden_body=keep``): a shallow copy sharing the body and
        the fits, whose topology and material regions put the hidden polygons back (:mod:`.hidden_body`);
        ``self`` when none is hidden. Vertices, skin and expressions are the same (hidden vertices stay)."""
        if self._kept.all():
            return self
        import copy

        from .hidden_body import with_body_polygons, with_body_regions

        view = copy.copy(self)
        view.topology = with_body_polygons(self.topology, self.inner.topology, self._kept, self.inner.name)
        view._regions = with_body_regions(self._regions, material_regions_of(self.inner), self._kept)
        view._kept, view.delete_hidden = np.ones_like(self._kept), False
        return view

    def without_hidden_body(self) -> "DressedPrior":
        """This prior less the body polygons its layers hide (MPFB2's rule), when it draws them
        (``delete_hidden=False``; ``export.hidden_body=delete`` writes it): a shallow copy sharing the body and the
        fits (:func:`.hidden_body.without_body_polygons`); ``self`` when it deletes them already or none is hidden."""
        if self.delete_hidden or not self._hidden_by_rule.any():
            return self
        import copy

        from .hidden_body import without_body_polygons

        view = copy.copy(self)
        view.topology, view._regions = without_body_polygons(self.topology, self._regions, self._hidden_by_rule)
        view._kept, view.delete_hidden = ~self._hidden_by_rule, True
        return view

    def _merge(self, body: MeshTopology, bindings: Sequence[Binding], meshes: list,
               template: torch.Tensor) -> MeshTopology:
        sizes, corners = body.polygon_sizes.cpu().numpy(), body.polygon_vertices.cpu().numpy()
        uv_corners = body.polygon_uvs.cpu().numpy()
        keep = self._kept_polygons(body, bindings)
        self._kept = keep
        corner_keep = np.repeat(keep, sizes)
        new_index = np.cumsum(keep) - 1
        triangle_keep = keep[body.triangle_polygon.cpu().numpy()]
        parts_sizes, parts_corners, parts_uv_corners = [sizes[keep]], [corners[corner_keep]], [uv_corners[corner_keep]]
        parts_triangles = [body.triangles.cpu().numpy()[triangle_keep]]
        parts_triangle_uvs = [body.triangle_uvs.cpu().numpy()[triangle_keep]]
        parts_triangle_polygon = [new_index[body.triangle_polygon.cpu().numpy()[triangle_keep]]]
        uvs = [body.uvs.cpu().numpy().astype(np.float64)]
        tiles = body.udim_tiles
        tile_names = {tile: self.inner.name for tile in tiles}
        next_tile = max(tiles) + 1 if tiles else 1001
        vertex_offset, uv_offset, polygon_offset = self.num_body_vertices, len(uvs[0]), int(keep.sum())
        groups = {name: torch.as_tensor(index) for name, index in body.vertex_groups.items()}
        self.layer_tiles: dict[str, int] = {}
        for name, mesh in zip(self.wear, meshes):
            if mesh.polygon_uvs is None:
                raise TopologyMismatchError(f"layer {name!r} has no UVs ({mesh!r} has no vt lines); its texture "
                                            f"cannot be baked")
            tile = next_tile
            next_tile += 1
            self.layer_tiles[name] = tile
            tile_names[tile] = name
            du, dv = _tile_offset(tile)
            # a layer's UVs are [0, 1]; the few a hair's cards put a hair outside stay in the layer's own tile
            uvs.append(np.clip(mesh.uvs, 0.0, 1.0 - 1e-6) + [du, dv])
            layer_corners = mesh.polygon_vertices + vertex_offset
            layer_uv_corners = mesh.polygon_uvs + uv_offset
            triangles, triangle_uvs, triangle_polygon = _fan(mesh.polygon_sizes, layer_corners, layer_uv_corners,
                                                             polygon_offset)
            parts_sizes.append(mesh.polygon_sizes)
            parts_corners.append(layer_corners)
            parts_uv_corners.append(layer_uv_corners)
            parts_triangles.append(triangles)
            parts_triangle_uvs.append(triangle_uvs)
            parts_triangle_polygon.append(triangle_polygon)
            groups[f"layer.{name}"] = torch.arange(vertex_offset, vertex_offset + mesh.num_vertices)
            vertex_offset += mesh.num_vertices
            uv_offset += len(mesh.uvs)
            polygon_offset += mesh.num_polygons
        skin_joints, skin_weights = self._merged_skin(body, bindings)
        deltas = self._merged_expressions(body, template)
        as_long = lambda parts: torch.as_tensor(np.concatenate(parts).astype(np.int64))  # noqa: E731
        used_uvs = np.concatenate(uvs)[np.concatenate(parts_uv_corners)]
        used = set((1001 + np.floor(used_uvs[:, 0]) + 10 * np.floor(used_uvs[:, 1])).astype(int).tolist())
        tile_names = {tile: name for tile, name in tile_names.items() if tile in used}  # a tile all hidden is gone
        return MeshTopology(
            triangles=as_long(parts_triangles), polygon_sizes=as_long(parts_sizes),
            polygon_vertices=as_long(parts_corners), uvs=torch.as_tensor(np.concatenate(uvs), dtype=torch.float32),
            polygon_uvs=as_long(parts_uv_corners), triangle_uvs=as_long(parts_triangle_uvs),
            triangle_polygon=as_long(parts_triangle_polygon), num_vertices=vertex_offset,
            skin_joints=skin_joints, skin_weights=skin_weights, joint_names=body.joint_names,
            joint_parents=body.joint_parents, expression_names=body.expression_names, expression_deltas=deltas,
            vertex_groups=groups, tile_names=tile_names)

    def _merged_skin(self, body: MeshTopology, bindings: Sequence[Binding]):
        if body.skin_weights is None or body.skin_joints is None:
            return None, None
        influences = int(body.skin_weights.shape[1])
        joints, weights = [body.skin_joints.cpu().long()], [body.skin_weights.cpu().float()]
        for binding in bindings:
            layer_joints, layer_weights = layer_skin(binding, body.skin_joints, body.skin_weights,
                                                     self._template_to_body, influences)
            joints.append(layer_joints)
            weights.append(layer_weights)
        return torch.cat(joints), torch.cat(weights)

    def _merged_expressions(self, body: MeshTopology, template: torch.Tensor) -> torch.Tensor | None:
        if body.expression_deltas is None or not len(body.expression_names):
            return None
        deltas = body.expression_deltas.cpu().double()  # [E, N, 3]
        template_deltas = deltas[:, torch.as_tensor(self._template_to_body)]  # [E, T, 3]
        base = template[None]
        with torch.no_grad():
            layers = [fit(base + template_deltas) - fit(base) for fit in self.layer_fits]
        return torch.cat([deltas, *layers], dim=1).float()

    def _merge_regions(self, bindings: Sequence[Binding], meshes: list) -> MaterialRegions:
        regions = material_regions_of(self.inner)
        names, roughness, metalness = list(regions.names), list(regions.roughness), list(regions.metalness)
        polygon_region = [regions.polygon_region.cpu().long()[torch.as_tensor(self._kept)]]
        sources = [regions.source]
        for name, binding, mesh in zip(self.wear, bindings, meshes):
            surface = layer_surface(binding)
            names.append(f"layer.{name}")
            roughness.append(surface.roughness)
            metalness.append(surface.metalness)
            polygon_region.append(torch.full((mesh.num_polygons,), len(names) - 1, dtype=torch.int64))
            sources.append(f"{name}: {surface.source}")
        return MaterialRegions(tuple(names), tuple(roughness), tuple(metalness), torch.cat(polygon_region),
                               "; ".join(s for s in sources if s))
