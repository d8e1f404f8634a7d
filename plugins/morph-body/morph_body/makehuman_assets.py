"""MakeHuman's system assets (CC0) as a catalogue of layers for the body prior's base mesh ``hm08``.

What: the clothes, hair, eyebrows, eyelashes, teeth, tongue and proxy topologies of MakeHuman's
assets repository (https://github.com/makehumancommunity/makehuman-assets), at the commit
:data:`COMMIT`: every ``.obj``, ``.mhclo``, ``.proxy``, ``.mhmat``, ``.mhw`` file of ``base/clothes``,
``base/hair``, ``base/eyebrows``, ``base/eyelashes``, ``base/teeth``, ``base/tongue``,
``base/proxymeshes`` and ``base/eyes``, plus ``LICENSE.txt`` and ``README.md`` (:data:`FILES`,
187 files, 25 MB; images are kept in Git LFS there and are not fetched). Licence: CC0 1.0 since
September 2020 (``LICENSE.txt``; each file's header says so). They bind to ``hm08``, the base mesh
anny ships and the body prior is built from.

Where (lookup order, all offline): ``$MORPH_MAKEHUMAN_ASSETS`` (an unpacked copy: the folder holding
``base/``, or one holding ``makehuman-assets/base/``), then the folder ``morph assets fetch
makehuman`` fills, ``<morph cache>/makehuman/<COMMIT>/makehuman-assets``. Fetching downloads each
file from ``raw.githubusercontent.com`` at :data:`COMMIT` and checks it against its recorded SHA-256
(:mod:`morph.layers.pinned`).

Frame: the files are y-up decimetres facing +z (:data:`morph.layers.Y_UP_DECIMETRES`), the frame
anny reads ``base.obj`` in before its ``0.1 · Rx(90°)``; fits take and give morph-world vertices.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path, PurePosixPath

from morph.errors import PriorFileError
from morph.layers import Asset, AssetCatalogue, fetch_pinned_files, verify_pinned_files
from morph.owned_folder import FolderKind
from morph.paths import cache_dir

from .makehuman_files import COMMIT, FILES

__all__ = ["COMMIT", "FILES", "ENV_VAR", "REPOSITORY_URL", "BASE_URL", "LICENCE", "BODY_VERTICES",
           "catalogue", "locate_assets", "fetch_assets", "binding_paths", "list_assets", "download_hint", "record_files"]

ENV_VAR = "MORPH_MAKEHUMAN_ASSETS"
REPOSITORY_URL = "https://github.com/makehumancommunity/makehuman-assets"
BASE_URL = f"https://raw.githubusercontent.com/makehumancommunity/makehuman-assets/{COMMIT}"
LICENCE = "CC0-1.0"
FOLDER = "makehuman-assets"
#: ``hm08`` vertices 0–13379 are the body's skin; the rest are helper geometry (tongue, eyes, eyelash
#: strips, teeth, genitals, tights, skirt, hair cap; the ``g`` groups of anny's ``base.obj``)
BODY_VERTICES = 13380
#: a folder ``fetch`` made: only such a folder is ever replaced
_FETCHED = FolderKind("makehuman-assets", ("**",), what="fetched MakeHuman assets folder")


def download_hint() -> str:
    return (f"download {REPOSITORY_URL} at commit {COMMIT} (its base/ folder; CC0) and set ${ENV_VAR} to the "
            f"folder holding base/, or run `morph assets fetch makehuman` with network access "
            f"(it fills {fetch_target()})")


def fetch_target(dest: str | os.PathLike | None = None) -> Path:
    """The folder ``fetch`` fills: ``DEST/makehuman-assets``, by default in the morph cache (not created here)."""
    root = Path(dest).expanduser() if dest is not None else cache_dir("makehuman", COMMIT, create=False)
    return root / FOLDER


def _as_assets_folder(path: Path) -> Path:
    return path / FOLDER if not (path / "base").is_dir() and (path / FOLDER / "base").is_dir() else path


def locate_assets() -> Path | None:
    """The folder holding ``base/`` (see the module doc), or None when neither place has it.

    ``$MORPH_MAKEHUMAN_ASSETS`` naming a folder without ``base/`` is an error (a typo should not
    fall back silently to another copy)."""
    value = os.environ.get(ENV_VAR)
    if value:
        folder = _as_assets_folder(Path(value).expanduser())
        if not (folder / "base").is_dir():
            raise PriorFileError(f"${ENV_VAR}={value} holds no base/ folder of MakeHuman's assets; "
                                 f"{download_hint()}")
        return folder.resolve()
    fetched = fetch_target()
    return fetched if not verify_pinned_files(fetched, FILES) else None


def fetch_assets(dest: str | os.PathLike | None = None, url: str | None = None,
                 progress: bool | None = None) -> Path:
    """Download :data:`FILES` (checked) into :func:`fetch_target`; returns the folder. A complete one is kept."""
    return fetch_pinned_files(list(FILES), url or BASE_URL, fetch_target(dest), _FETCHED,
                              what=f"MakeHuman assets {COMMIT[:7]}", hint=download_hint(),
                              record={"repository": REPOSITORY_URL, "commit": COMMIT, "license": LICENCE},
                              progress=progress)


def binding_paths() -> list[str]:
    """The catalogue's binding files (``base/KIND/FOLDER/NAME.mhclo|.proxy``), in :data:`FILES` order."""
    return [item.path for item in FILES if item.path.endswith((".mhclo", ".proxy"))]


def _obj_faces(path: Path) -> int:
    data = path.read_bytes()
    return data.count(b"\nf ") + data.startswith(b"f ")


def list_assets() -> list[Asset]:
    """Every asset, with counts read from the files when :func:`locate_assets` finds them."""
    from morph.layers import read_binding

    folder = locate_assets()
    assets = []
    for relative in binding_paths():
        kind, name = PurePosixPath(relative).parts[1], PurePosixPath(relative).stem
        if folder is None or not (folder / relative).is_file():
            assets.append(Asset(kind=kind, name=name, licence=LICENCE))
            continue
        binding = read_binding(folder / relative)
        faces = _obj_faces(binding.obj_file) if binding.obj_file and binding.obj_file.is_file() else None
        assets.append(Asset(kind=kind, name=name, licence=LICENCE, vertices=binding.num_vertices, faces=faces,
                            tags=tuple(tag for tag in binding.tags if tag != "MakeHuman™"),
                            helper_vertices=int((binding.indices >= BODY_VERTICES).any(axis=1).sum()),
                            hidden_vertices=int(binding.delete_vertices.size), binding=folder / relative))
    return assets


def _status() -> str:
    try:
        folder = locate_assets()
    except PriorFileError as error:
        return str(error)
    if folder is None:
        return f"not on this machine; {download_hint()}"
    source = f"${ENV_VAR}" if os.environ.get(ENV_VAR) else "the fetch cache"
    missing = verify_pinned_files(folder, FILES)
    return f"present in {folder} (from {source})" + (f"; {len(missing)} files missing or changed, e.g. {missing[0]}"
                                                    if missing else "")


def catalogue() -> AssetCatalogue:
    """The ``makehuman`` catalogue (hook ``morph_asset_catalogues``); builds nothing, touches no network."""
    return AssetCatalogue(
        name="makehuman", plugin="body",
        description="MakeHuman system assets: 20 clothes (13 suits, 6 shoes, a hat), 10 hair styles, 12 eyebrows, "
                    "4 eyelashes, 6 teeth, a tongue, 7 proxy topologies; bound to hm08",
        source=f"{REPOSITORY_URL} @ {COMMIT}", licence=LICENCE, env_var=ENV_VAR, locate=locate_assets,
        status=_status, assets=list_assets, fetch=lambda dest, url: fetch_assets(dest, url),
        template="hm08")


def record_files(folder: str | os.PathLike) -> str:
    """The :data:`FILES` table of an unpacked copy, as Python source (for a maintainer moving :data:`COMMIT`):
    ``python -m morph_body.makehuman_assets FOLDER > morph_body/makehuman_files.py``, then set the commit."""
    from morph.digest import file_sha256

    folder = Path(folder)
    rows = sorted(path.relative_to(folder).as_posix() for path in folder.rglob("*")
                  if path.is_file() and path.relative_to(folder).parts[0] in ("base", "LICENSE.txt", "README.md"))
    lines = [f'    PinnedFile("{row}", {(folder / row).stat().st_size}, "{file_sha256(folder / row)}"),' for row in rows]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - a maintainer's tool
    print(record_files(sys.argv[1]))
