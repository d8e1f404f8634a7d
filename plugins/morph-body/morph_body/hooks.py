"""morph-body's hooks: MakeHuman's assets as the ``makehuman`` catalogue (``morph assets list|fetch``).

Imports no torch (``morph --help`` loads every hooks module): the catalogue reads files only when
it is listed or fetched.
"""

from __future__ import annotations

from morph.hooks import hookimpl

__all__ = ["morph_asset_catalogues"]


@hookimpl
def morph_asset_catalogues() -> list:
    from .makehuman_assets import catalogue

    return [catalogue()]
