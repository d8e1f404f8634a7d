"""From ``geometry.wear`` to a dressed prior: find the prior's catalogue, resolve ``auto``, check the rules, wrap.

The catalogue of a prior is the one whose ``plugin`` is the prior's name (the body plugin's
``makehuman`` catalogue binds to ``hm08``, the body prior's template).
"""

from __future__ import annotations

from typing import Any, Sequence

from ..errors import ConfigError
from .binding import read_binding
from .catalogue import AssetCatalogue, asset_catalogues
from ..config.wear import DEFAULT_CLEARANCE_M
from .wear import AUTO, MOUTH_GROUP, asset_slot, choose_outfit, outfit_assets

__all__ = ["LIFTED_SLOTS", "catalogue_for_prior", "check_template", "resolve_wear", "dress"]


def catalogue_for_prior(prior_name: str) -> AssetCatalogue:
    """The asset catalogue made for ``prior_name``'s template; ``ConfigError`` saying which priors have one."""
    catalogues = asset_catalogues()
    for catalogue in catalogues:
        if catalogue.plugin == prior_name:
            return catalogue
    offered = ", ".join(f"{c.name} (for geometry.name={c.plugin})" for c in catalogues) or "none installed"
    raise ConfigError(f"geometry.wear needs an asset catalogue made for prior {prior_name!r}'s template, and no "
                      f"installed plugin offers one (catalogues: {offered}); leave geometry.wear empty for the "
                      f"bare {prior_name} prior")


def check_template(prior: Any, catalogue: AssetCatalogue) -> None:
    """ConfigError unless ``prior`` numbers its template as ``catalogue``'s bindings do.

    A binding names template vertices by number; a prior file built before it carried the template
    (the body prior before sampler version 4, numbered in anny's order without the helpers) would
    put every layer in the wrong place without any error, so the prior must say which template it has.
    """
    if not catalogue.template:
        return
    model = getattr(prior, "model", None)
    have = str(getattr(model, "metadata", {}).get("template", "")) if model is not None else ""
    if have != catalogue.template:
        found = f"template {have!r}" if have else "no template (it predates the helper vertices)"
        raise ConfigError(f"geometry.wear: catalogue {catalogue.name!r} binds to template {catalogue.template!r}, but "
                          f"this {prior.name} prior file has {found}; rebuild it (geometry.rebuild=true, or "
                          f"`morph prior build` for an explicit geometry.path) and wear the layers again")


def has_mouth(prior: Any) -> bool:
    """Whether teeth and a tongue may be worn: the prior's topology has a ``mouth_cavity`` vertex group."""
    return MOUTH_GROUP in prior.topology.vertex_groups


def resolve_wear(wear: Sequence[str], prompt: str, prior: Any) -> tuple[AssetCatalogue, list]:
    """``geometry.wear`` -> (the catalogue, its checked assets in wear order); ``[auto]`` reads ``prompt``."""
    names = [str(name) for name in wear]
    catalogue = catalogue_for_prior(prior.name)
    check_template(prior, catalogue)
    assets = catalogue.assets()
    mouth = has_mouth(prior)
    if AUTO in names:
        if len(names) > 1:
            raise ConfigError(f"geometry.wear={names} mixes {AUTO!r} with asset names; give either auto or names")
        names = choose_outfit(prompt, assets, mouth)
        if not names:
            raise ConfigError(f"geometry.wear=auto found no layers of catalogue {catalogue.name!r} on this machine: "
                              f"{catalogue.status()}")
    return catalogue, outfit_assets(names, catalogue, mouth, assets)


#: the slots whose layers are lifted off the skin they cover (:mod:`morph.layers.clearance`): brows, lashes, teeth
#: and a tongue sit on or in the body by design
LIFTED_SLOTS = ("suit", "shoes", "hat", "hair")


def dress(prior: Any, wear: Sequence[str], prompt: str = "", delete_hidden: bool = True,
          clearance: float = DEFAULT_CLEARANCE_M, tuck_skin: bool = True) -> Any:
    """``prior`` wearing ``wear`` (names or ``[auto]``) as a :class:`~morph.layers.outfit.DressedPrior`;
    ``prior`` itself when ``wear`` is empty (the bare body).

    ``clearance``: how far the layers of :data:`LIFTED_SLOTS` are kept off the visible skin (metres on the
    body prior; ``geometry.clearance``); 0 leaves every layer where its binding puts it. ``tuck_skin``: also push the
    visible skin under those layers ``clearance`` below the cloth (:mod:`morph.layers.tuck`; ``geometry.tuck_skin``)."""
    if not wear:
        return prior
    from .fit import Y_UP_DECIMETRES
    from .outfit import DressedPrior

    catalogue, assets = resolve_wear(wear, prompt, prior)
    bindings = [read_binding(asset.binding) for asset in assets]
    frame = getattr(catalogue, "frame", None) or Y_UP_DECIMETRES
    clearances = [float(clearance) if asset_slot(asset) in LIFTED_SLOTS else 0.0 for asset in assets]
    return DressedPrior(prior, bindings, frame, delete_hidden, clearances, tuck_skin=tuck_skin)
