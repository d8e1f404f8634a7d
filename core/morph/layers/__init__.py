"""Layers bound to a prior's template: garments, hair, brows, lashes, teeth, proxy topologies.

A layer is a mesh of its own (quads, UVs) plus a binding file (MakeHuman's ``.mhclo``/``.proxy``)
that ties each of its vertices to three template vertices (:mod:`.binding`); :class:`LayerFit`
(:mod:`.fit`) places it on any body of that template, linearly and differentiably. Catalogues of
layers (e.g. MakeHuman's system assets) come from plugins through the ``morph_asset_catalogues``
hook (:mod:`.catalogue`); :mod:`.pinned` downloads a catalogue's files checked against recorded
SHA-256 digests. :class:`DressedPrior` (:mod:`.outfit`) wears layers on a prior as one mesh;
:func:`dress` builds it from ``geometry.wear`` (:mod:`.dressing`, rules and ``auto`` in :mod:`.wear`).

Names are imported lazily, so listing catalogues (``morph assets list``) does not import torch.
"""

from __future__ import annotations

from ..lazy import attach

_EXPORTS = {
    **{name: "morph.layers.binding" for name in ("AxisReference", "Binding", "read_binding")},
    **{name: "morph.layers.fit" for name in ("BindingFrame", "WORLD_FRAME", "Y_UP_DECIMETRES", "LayerFit")},
    **{name: "morph.layers.mesh" for name in ("read_layer_mesh", "layer_world_vertices")},
    **{name: "morph.layers.catalogue" for name in ("Asset", "AssetCatalogue", "asset_catalogues", "find_catalogue")},
    **{name: "morph.layers.outfit" for name in ("DressedPrior", "hidden_polygons")},
    **{name: "morph.layers.skin" for name in ("layer_skin", "nearest_body_vertex")},
    **{name: "morph.layers.wear" for name in ("SLOTS", "AUTO_WORDS", "asset_slot", "outfit_assets", "choose_outfit")},
    **{name: "morph.layers.dressing" for name in ("catalogue_for_prior", "resolve_wear", "dress")},
    **{name: "morph.layers.config" for name in ("WearConfig", "wear_settings")},
    **{name: "morph.layers.material" for name in ("LayerSurface", "layer_surface")},
    **{name: "morph.layers.pinned" for name in ("PinnedFile", "fetch_pinned_files", "offline", "verify_pinned_files")},
}

__getattr__, __dir__, __all__ = attach(__name__, _EXPORTS)
