"""Levels of detail of a finished body: a proxy topology fitted to the same shape, on the same skeleton.

MakeHuman's ``.proxy`` files (catalogue kind ``proxymeshes``: ``proxy741``, ``male1591``,
``female1605``…) bind a whole alternative body mesh to the template as a ``.mhclo`` binds a garment.
A :class:`Lod` is one of them on one prior:

* vertices: the proxy's binding fitted (:class:`~morph.layers.fit.LayerFit`) to the BARE prior's
  template (``template_vertices(coeffs)``; a :class:`~morph.layers.outfit.DressedPrior`'s inner
  prior: the clothes are not part of the body a proxy replaces), world frame;
* topology: the proxy's own quads and triangles and its UVs, in tile 1001 (a proxy is one part);
* skin: :func:`~morph.layers.skin.layer_skin` from the body vertices each proxy vertex is bound
  to, the rule the layers use, so the LOD deforms with the same joints;
* joints, bounds, rig, humanoid map: the prior's — the LOD is the same asset, not a new one;
* expressions: the prior's targets (e.g. the body's 52 ARKit actions) carried onto the proxy through its
  binding, as a layer carries them (each proxy vertex follows the three body vertices it is bound to), so a
  LOD's face still talks and blinks in an engine; and one material region with morph's default (MPFB2's skin
  roughness).

It keeps the prior interface (``vertices``, ``joints``, ``topology``, ``bounds``…), so
:func:`morph.animation.asset.asset_at_rest` (A or T rest) and every exporter take it unchanged.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch

from ..errors import ConfigError, TopologyMismatchError
from ..types import MaterialRegions, MeshTopology
from .binding import Binding, read_binding
from .fit import BindingFrame, LayerFit, Y_UP_DECIMETRES
from .mesh import read_layer_mesh
from .outfit import _fan
from .skin import layer_skin, nearest_body_vertex

__all__ = ["Lod", "PROXY_KIND", "bare_prior", "check_lods", "lod_bindings", "build_lods"]

#: the catalogue kind of a whole alternative body topology (MakeHuman's ``proxymeshes``)
PROXY_KIND = "proxymeshes"


def bare_prior(prior: Any) -> Any:
    """The body without its layers: a DressedPrior's ``inner``, else ``prior`` itself."""
    from .outfit import DressedPrior

    return prior.inner if isinstance(prior, DressedPrior) else prior


def _template(prior: Any, coeffs: torch.Tensor) -> torch.Tensor:
    template_vertices = getattr(prior, "template_vertices", None)
    return template_vertices(coeffs) if callable(template_vertices) else prior.vertices(coeffs)


class Lod:
    """One proxy ``binding`` on ``prior`` (module doc); the prior interface over the proxy's mesh.

    Args:
        prior: the run's prior (dressed or not; the LOD fits the bare body).
        binding: the proxy's binding (:func:`morph.layers.read_binding` of a ``.proxy``).
        frame: the binding file's frame (MakeHuman's y-up decimetres by default).

    Attributes beyond the prior's: ``lod_name`` (the proxy's file stem), ``inner`` (the bare prior),
    ``fit`` (its :class:`LayerFit`).
    """

    def __init__(self, prior: Any, binding: Binding, frame: BindingFrame = Y_UP_DECIMETRES) -> None:
        self.inner = bare_prior(prior)
        self.lod_name = binding.path.stem
        body = self.inner.topology
        zero = torch.zeros(1, int(self.inner.num_coefficients), device=self.inner.bounds[0].device)
        with torch.no_grad():
            template = _template(self.inner, zero)[0].detach().cpu().double()
        index = getattr(self.inner, "template_body_index", None)
        if index is None:
            index = np.arange(int(body.num_vertices), dtype=np.int64)
        index = np.asarray(index.cpu() if isinstance(index, torch.Tensor) else index, np.int64)
        self.fit = LayerFit(binding, template, frame)  # float64 until the expression targets are carried over
        mesh = read_layer_mesh(binding)
        if mesh.polygon_uvs is None:
            raise TopologyMismatchError(f"proxy {self.lod_name!r} has no UVs ({binding.obj_file} has no vt lines); "
                                        f"its texture cannot be baked")
        # a proxy's UVs are [0, 1]: the few on the edge stay in tile 1001
        uvs = np.clip(np.asarray(mesh.uvs, np.float64), 0.0, 1.0 - 1e-6)
        triangles, triangle_uvs, triangle_polygon = _fan(np.asarray(mesh.polygon_sizes),
                                                         np.asarray(mesh.polygon_vertices),
                                                         np.asarray(mesh.polygon_uvs), 0)
        template_to_body = nearest_body_vertex(template.numpy(), index)
        skin_joints = skin_weights = None
        if body.skin_joints is not None and body.skin_weights is not None:
            skin_joints, skin_weights = layer_skin(binding, body.skin_joints, body.skin_weights,
                                                   template_to_body, int(body.skin_weights.shape[1]))
        expression_deltas = self._expressions(body, template, template_to_body)
        self.fit.to(torch.float32)
        as_long = lambda values: torch.as_tensor(np.asarray(values, np.int64))  # noqa: E731
        self.topology = MeshTopology(
            triangles=as_long(triangles), polygon_sizes=as_long(mesh.polygon_sizes),
            polygon_vertices=as_long(mesh.polygon_vertices), uvs=torch.as_tensor(uvs, dtype=torch.float32),
            polygon_uvs=as_long(mesh.polygon_uvs), triangle_uvs=as_long(triangle_uvs),
            triangle_polygon=as_long(triangle_polygon), num_vertices=int(mesh.num_vertices),
            skin_joints=skin_joints, skin_weights=skin_weights, joint_names=body.joint_names,
            joint_parents=body.joint_parents,
            expression_names=body.expression_names if expression_deltas is not None else (),
            expression_deltas=expression_deltas)

    def _expressions(self, body: MeshTopology, template: torch.Tensor,
                     template_to_body: np.ndarray) -> torch.Tensor | None:
        """[E, M, 3] float32: the body's expression targets carried onto the proxy, or None for a prior without.

        A proxy vertex follows its three bound vertices (a helper vertex the skin vertex nearest it), as a layer
        follows an expression (:class:`~morph.layers.outfit.DressedPrior`): the fit of the template moved by each
        target, less the fit of the template at rest, on the mean shape."""
        if body.expression_deltas is None or not len(body.expression_names):
            return None
        deltas = body.expression_deltas.cpu().double()[:, torch.as_tensor(template_to_body)]  # [E, T, 3]
        with torch.no_grad():
            return (self.fit(template[None] + deltas) - self.fit(template[None])).float()

    @property
    def num_polygons(self) -> int:
        return int(self.topology.polygon_sizes.numel())

    def vertices(self, coeffs: torch.Tensor) -> torch.Tensor:
        """coeffs [B, K] -> [B, M, 3] world: the proxy fitted to the bare body's template at that shape."""
        template = _template(self.inner, coeffs)
        return self.fit(template.to(self.fit.weights.dtype)).to(template.dtype)

    def joints(self, coeffs: torch.Tensor) -> torch.Tensor:
        return self.inner.joints(coeffs)

    def to(self, device) -> "Lod":
        self.fit.to(device)
        return self

    def material_regions(self) -> MaterialRegions:
        """One region, morph's default (a proxy is all skin)."""
        return MaterialRegions.uniform(self.num_polygons)

    def __getattr__(self, name: str) -> Any:
        # bounds, num_coefficients, version, rig, rest_pose, humanoid_bones, is_rigged… are the prior's;
        # not its model nor its template (the body's, not this mesh's)
        if name.startswith("__") or name in ("inner", "model", "fit") or name.startswith("template_") \
                or name == "num_template_vertices":
            raise AttributeError(f"{type(self).__name__} has no {name!r} (the body's is .inner.{name})")
        return getattr(self.inner, name)


def _proxies(catalogue: Any) -> list:
    return [asset for asset in catalogue.assets() if asset.kind == PROXY_KIND]


def lod_bindings(names: Sequence[str], prior: Any) -> tuple[Any, list[Binding]]:
    """``export.lods`` -> (the prior's catalogue, the proxies' bindings in order); ``ConfigError`` naming
    the value, the proxies the catalogue offers and ``morph assets list`` for a name it has no proxy for."""
    from .dressing import catalogue_for_prior, check_template

    names = [str(name) for name in names]
    if not names:
        return None, []
    bare = bare_prior(prior)
    try:
        catalogue = catalogue_for_prior(bare.name)
    except ConfigError:
        raise ConfigError(f"export.lods={names}: no installed asset catalogue is made for prior {bare.name!r}'s "
                          f"template, so it has no proxy meshes; leave export.lods empty (`morph assets list` shows "
                          f"the catalogues)") from None
    check_template(bare, catalogue)
    proxies = {asset.name: asset for asset in _proxies(catalogue)}
    offered = ", ".join(sorted(proxies)) or "none"
    if len(set(names)) != len(names):
        raise ConfigError(f"export.lods={names} names a proxy twice; give each once")
    bindings = []
    for name in names:
        asset = proxies.get(name)
        if asset is None:
            raise ConfigError(f"export.lods: {name!r} is not a proxy mesh of catalogue {catalogue.name!r} "
                              f"(proxies: {offered}); `morph assets list` shows every asset and its kind")
        if asset.binding is None:
            raise ConfigError(f"export.lods: proxy {name!r} is not on this machine ({catalogue.status()}); "
                              f"`morph assets fetch {catalogue.name}` gets it (`morph assets list` shows the rest)")
        bindings.append(read_binding(asset.binding))
    return catalogue, bindings


def check_lods(names: Sequence[str], prior: Any) -> None:
    """``ConfigError`` now, before a run starts, for an ``export.lods`` the prior's catalogue cannot serve."""
    lod_bindings(names, prior)


def build_lods(names: Sequence[str], prior: Any) -> list[Lod]:
    """One :class:`Lod` per name of ``export.lods`` on ``prior``, in order."""
    catalogue, bindings = lod_bindings(names, prior)
    if not bindings:
        return []
    frame = getattr(catalogue, "frame", None) or Y_UP_DECIMETRES
    return [Lod(prior, binding, frame) for binding in bindings]
