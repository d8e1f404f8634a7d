"""A run's prior dressed as its config says (``geometry.wear``, ``geometry.delete_hidden``): one place for
the run (:func:`morph.run.session.build_session`) and for every command that rebuilds a run's prior from its
folder (:func:`morph.run.folder.rebuild_prior`: ``morph edit``, ``swap-texture``, ``animate``, ``render``, ``view``).

``auto`` is resolved with the run's prompt when the run starts; the names it chose are recorded in
``run.json`` (``wear``), and a rebuild wears those, so a later catalogue (or a new word table) cannot
change what a finished run wears. ``config.yaml`` keeps what the user asked.
"""

from __future__ import annotations

from typing import Any, Sequence

__all__ = ["dress_for_run", "worn_layers"]


def dress_for_run(prior: Any, config: Any, prompt: str, recorded: Sequence[str] | None = None) -> Any:
    """``prior`` wearing the config's layers (``recorded``: the names a finished run's ``run.json`` lists,
    worn instead of resolving ``auto`` again); ``prior`` itself for the bare body."""
    from ..layers import dress, wear_settings

    settings = wear_settings(config)
    if not settings.wear:
        return prior
    return dress(prior, list(recorded) if recorded else settings.wear, prompt, settings.delete_hidden,
                 settings.clearance)


def worn_layers(prior: Any) -> list[str] | None:
    """The layer names a dressed prior wears (for ``run.json``), None for a bare one."""
    wear = getattr(prior, "wear", None)
    return list(wear) if isinstance(wear, tuple) else None
