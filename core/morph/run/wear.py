"""A run's prior dressed as its config says (``geometry.wear``, ``geometry.delete_hidden``): one place for
the run (:func:`morph.run.session.build_session`) and for every command that rebuilds a run's prior from its
folder (:func:`morph.run.folder.rebuild_prior`: ``morph edit``, ``swap-texture``, ``animate``, ``render``, ``view``).

``auto`` is resolved with the run's prompt when the run starts; the names it chose are recorded in
``run.json`` (``wear``), and a rebuild wears those, so a later catalogue (or a new word table) cannot
change what a finished run wears. ``config.yaml`` keeps what the user asked.

What is drawn and optimised and what is exported may differ: ``geometry.delete_hidden`` drops the body
polygons the layers hide from the mesh the run renders; ``export.hidden_body`` (:func:`export_view`)
says whether the exported body lacks them too (``delete``, the default) or holds them (``keep``).
Every writer (:func:`morph.run.writer.write_run_outputs`, ``morph animate``, ``morph vrm``) and the bake
of a run's textures take the export view, so the texels of kept polygons are baked.
"""

from __future__ import annotations

from typing import Any, Sequence

__all__ = ["dress_for_run", "worn_layers", "hidden_body_setting", "export_view"]


def dress_for_run(prior: Any, config: Any, prompt: str, recorded: Sequence[str] | None = None) -> Any:
    """``prior`` wearing the config's layers (``recorded``: the names a finished run's ``run.json`` lists,
    worn instead of resolving ``auto`` again); ``prior`` itself for the bare body."""
    from ..layers import dress, wear_settings

    settings = wear_settings(config)
    if not settings.wear:
        return prior
    return dress(prior, list(recorded) if recorded else settings.wear, prompt, settings.delete_hidden,
                 settings.clearance, settings.tuck_skin)


def worn_layers(prior: Any) -> list[str] | None:
    """The layer names a dressed prior wears (for ``run.json``), None for a bare one."""
    wear = getattr(prior, "wear", None)
    return list(wear) if isinstance(wear, tuple) else None


def hidden_body_setting(config: Any | None) -> str:
    """``export.hidden_body`` of a run's config: "delete" (also without a config, or for configs older than the
    key) or "keep"; ``ConfigError`` naming the choices for any other recorded value."""
    from ..config import recorded_value
    from ..errors import ConfigError
    from .config import HiddenBody

    value = str(recorded_value(config, "export.hidden_body", HiddenBody.delete.value))
    if value not in HiddenBody.__members__:
        raise ConfigError(f"export.hidden_body={value!r} is not a choice; use one of "
                          f"{', '.join(HiddenBody.__members__)} (e.g. export.hidden_body=delete)")
    return value


def export_view(prior: Any, config: Any | None) -> Any:
    """The prior the outputs are written from, whatever the run draws (``geometry.delete_hidden``): with
    ``export.hidden_body=keep`` a dressed prior with every body polygon
    (:meth:`morph.layers.DressedPrior.with_hidden_body`), with ``delete`` one without the polygons its layers hide
    (:meth:`~morph.layers.DressedPrior.without_hidden_body`); a bare prior is itself."""
    keep = hidden_body_setting(config) == "keep"
    view = getattr(prior, "with_hidden_body" if keep else "without_hidden_body", None)
    return view() if callable(view) else prior
