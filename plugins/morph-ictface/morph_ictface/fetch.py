"""Download the public ICT-FaceKit archive and unpack its ``FaceXModel/`` folder.

By fetching you accept the ICT-FaceKit MIT licence (Copyright (c) 2020 USC Institute for
Creative Technologies); the model is never bundled with morph. The default URL is GitHub's
archive of the commit the test data comes from; any ``http(s)://`` or ``file://`` URL of a
``.tar(.gz|.xz)`` or ``.zip`` that contains a ``FaceXModel/`` folder at any depth works.

A sha256 can be given as an argument or pip-style in the URL (``…/archive.tar.gz#sha256=<hex>``);
on a mismatch nothing is unpacked and the download is deleted. GitHub does not promise
byte-identical archives over time, so the default URL carries no pinned digest: without one the
computed sha256 is recorded in ``FaceXModel/.morph-fetch.json`` and the unpacked folder is
checked for the neutral mesh and ``vertex_indices.json``. Streaming uses ``urllib`` (hand-written
because the archive is not on the Hugging Face Hub, and urllib also serves ``file://``).
"""

from __future__ import annotations

import os
import shutil
import tarfile
import tempfile
import urllib.error
import urllib.request
import zipfile
from pathlib import Path, PurePosixPath
from urllib.parse import urldefrag

from morph.atomic import write_json
from morph.digest import file_sha256
from morph.owned_folder import FolderKind, check_replaceable, replace_folder
from morph.errors import ConfigError, OutputExistsError, PriorFileError

from .source import NEUTRAL, REPOSITORY_URL, VERTEX_INDICES, fetch_root

__all__ = ["DEFAULT_COMMIT", "DEFAULT_URL", "fetch_facekit"]

DEFAULT_COMMIT = "da5f95a607f5e6b37755b38d3385d7f2853732e5"
DEFAULT_URL = f"{REPOSITORY_URL}/archive/{DEFAULT_COMMIT}.tar.gz"
_CHUNK = 1 << 20


#: a FaceXModel/ this module unpacked: only such a folder is replaced (never one unpacked by hand)
_FETCHED = FolderKind("ict-facekit", ("**",), legacy_proof=".morph-fetch.json", what="fetched FaceXModel folder")


def _split_checksum(url: str, sha256: str | None) -> tuple[str, str | None]:
    url, fragment = urldefrag(url)
    from_url = fragment[len("sha256="):] if fragment.startswith("sha256=") else None
    if sha256 and from_url and sha256.lower() != from_url.lower():
        raise ConfigError(f"two different sha256 values: {sha256} (argument) and {from_url} (URL)")
    expected = (sha256 or from_url or "").lower() or None
    if expected is not None and (len(expected) != 64 or any(c not in "0123456789abcdef" for c in expected)):
        raise ConfigError(f"sha256 {expected!r} is not 64 hexadecimal digits")
    return url, expected


def _download(url: str, target: Path, progress: bool | None) -> str:
    """Stream ``url`` into ``target``; returns the sha256 of the file written."""
    from tqdm.auto import tqdm

    try:
        with urllib.request.urlopen(url, timeout=60) as response, open(target, "wb") as out:
            total = int(response.headers.get("Content-Length") or 0) or None
            with tqdm(total=total, unit="B", unit_scale=True, desc="ictface: downloading",
                      disable=None if progress is None else not progress, leave=False) as bar:
                for chunk in iter(lambda: response.read(_CHUNK), b""):
                    out.write(chunk)
                    bar.update(len(chunk))
    except (urllib.error.URLError, OSError, ValueError) as exc:
        raise PriorFileError(f"could not download {url} ({exc}); check the URL and the network, "
                             f"or download {REPOSITORY_URL} yourself and set $MORPH_ICT_FACEKIT "
                             f"to its FaceXModel folder") from exc
    return file_sha256(target)  # the one file hasher; the archive is read back from the page cache


def _model_members(names: list[str]) -> dict[str, str]:
    """Archive member name -> path inside FaceXModel/, for members under a FaceXModel folder."""
    chosen = {}
    for name in names:
        parts = PurePosixPath(name).parts
        if "FaceXModel" not in parts:
            continue
        relative = parts[parts.index("FaceXModel") + 1:]
        if relative and ".." not in relative and not PurePosixPath(name).is_absolute():
            chosen[name] = "/".join(relative)
    return chosen


def _unpack(archive: Path, folder: Path, url: str) -> int:
    """Copy the FaceXModel/ files of a tar or zip archive into ``folder``; returns the count."""
    if zipfile.is_zipfile(archive):
        with zipfile.ZipFile(archive) as package:
            files = [info.filename for info in package.infolist() if not info.is_dir()]
            members = _model_members(files)
            for name, relative in members.items():
                (folder / relative).parent.mkdir(parents=True, exist_ok=True)
                with package.open(name) as source, open(folder / relative, "wb") as out:
                    shutil.copyfileobj(source, out, _CHUNK)
            return len(members)
    try:
        with tarfile.open(archive, "r:*") as package:
            regular = {info.name: info for info in package.getmembers() if info.isfile()}
            members = _model_members(list(regular))
            for name, relative in members.items():
                (folder / relative).parent.mkdir(parents=True, exist_ok=True)
                with package.extractfile(regular[name]) as source, open(folder / relative, "wb") as out:
                    shutil.copyfileobj(source, out, _CHUNK)
            return len(members)
    except tarfile.TarError as exc:
        raise PriorFileError(f"{url} is neither a zip nor a tar archive ({exc}); point --url at "
                             f"an ICT-FaceKit archive") from exc


def fetch_facekit(url: str | None = None, dest: str | os.PathLike | None = None,
                  sha256: str | None = None, force: bool = False,
                  progress: bool | None = None) -> Path:
    """Download an ICT-FaceKit archive and unpack its FaceXModel/ into ``dest``; returns that folder.

    ``dest`` defaults to ``<morph cache>/ict-facekit`` (where the prior looks when no path is
    configured). An existing ``dest/FaceXModel`` with the neutral mesh is returned as is unless
    ``force``; a replaced folder is swapped in only once complete.
    """
    url, expected = _split_checksum(url or DEFAULT_URL, sha256)
    root = Path(dest).expanduser() if dest is not None else fetch_root()
    target = root / "FaceXModel"
    if (target / NEUTRAL).is_file() and not force:
        return target
    try:
        check_replaceable(target, _FETCHED)  # a FaceXModel folder morph did not fetch: refused before the download
    except OutputExistsError:
        raise OutputExistsError(f"{target} exists and is not a FaceKit folder morph fetched (it has no "
                                ".morph-folder marker of a fetch, or files a fetch does not unpack); it is kept: "
                                "move it away, or fetch into another --dest") from None
    created = [folder for folder in (root, *root.parents) if not folder.exists()]  # removed again on failure
    root.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=".tmp-ict-facekit-", suffix=".archive", dir=root)
    os.close(handle)
    archive = Path(name)
    done = False
    try:
        actual = _download(url, archive, progress)
        if expected is not None and actual != expected:
            raise PriorFileError(f"sha256 mismatch for {url}: expected {expected}, got {actual}; "
                                 f"the download is damaged or the URL serves another archive. "
                                 f"Nothing was unpacked")
        with replace_folder(target, _FETCHED, overwrite=True) as folder:
            count = _unpack(archive, folder, url)
            missing = [item for item in (NEUTRAL, VERTEX_INDICES) if not (folder / item).is_file()]
            if count == 0 or missing:
                raise PriorFileError(f"{url} holds no complete FaceXModel/ folder (missing "
                                     f"{', '.join(missing) or 'every file'}); use an archive of "
                                     f"{REPOSITORY_URL}")
            write_json(folder / ".morph-fetch.json", {"url": url, "sha256": actual,
                                                      "checked": expected is not None,
                                                      "files": count, "license": "MIT"})
        done = True
    finally:
        archive.unlink(missing_ok=True)
        if not done:
            _remove_empty(created)
    return target


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders a failed fetch created (deepest first), as long as they are still empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return  # not empty (or not ours to remove): leave it and everything above it
