"""Download a fixed list of files (one commit of a public repository), each checked against its SHA-256.

A catalogue (:mod:`morph.layers.catalogue`) records the files it needs as :class:`PinnedFile` rows
(path, size, digest) and a base URL (e.g. ``https://raw.githubusercontent.com/OWNER/REPO/COMMIT``);
:func:`fetch_pinned_files` fetches ``BASE/PATH`` for each, with the care ``huggingface_hub`` takes:

* each file streams into a content-addressed blob under ``<morph cache>/downloads/sha256/``
  (``HEX.incomplete`` while it arrives; an interrupted download resumes with an HTTP ``Range``
  request), is checked against its digest (a mismatch deletes it and names both digests), and is
  renamed to ``HEX`` only when it is right; a failed fetch keeps the files it has, so the next
  one downloads only the rest (blobs are removed once the target is in place);
* the target folder is built whole beside itself and moved into place (``morph.owned_folder.
  replace_folder``: marker first, the one overwrite rule): a complete target is used as it is, a
  folder morph did not fetch is kept and refused before anything downloads;
* offline (``HF_HUB_OFFLINE=1``, the switch every morph download obeys) or on a network error it
  fails in one line naming what to download and where to put it.

Streaming uses ``urllib`` (as ``morph prior fetch ictface`` does: these files are not on the Hugging
Face Hub, and ``urllib`` also serves ``file://`` URLs, which the tests use).
"""

from __future__ import annotations

import os
import shutil
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Iterable

from ..atomic import write_json
from ..digest import file_sha256
from ..errors import OutputExistsError, PriorFileError
from ..owned_folder import FolderKind, check_replaceable, replace_folder
from ..paths import cache_dir

__all__ = ["PinnedFile", "FETCH_RECORD", "offline", "verify_pinned_files", "fetch_pinned_files", "blob_folder"]

#: written last into a fetched folder: where its files came from
FETCH_RECORD = ".morph-fetch.json"
_CHUNK = 1 << 20
_TRUE = {"1", "on", "yes", "true"}


@dataclass(frozen=True)
class PinnedFile:
    """One file of a pinned download: POSIX ``path`` relative to the base URL and the target folder,
    its ``size`` in bytes and hex ``sha256``."""

    path: str
    size: int
    sha256: str

    def __post_init__(self) -> None:
        parts = PurePosixPath(self.path).parts
        if not parts or self.path.startswith("/") or ".." in parts:
            raise ValueError(f"pinned path {self.path!r} must be relative and stay inside its folder")


def offline() -> bool:
    """Whether downloads are switched off (``HF_HUB_OFFLINE``, read as ``huggingface_hub`` reads it)."""
    return os.environ.get("HF_HUB_OFFLINE", "").strip().lower() in _TRUE


def blob_folder(create: bool = False) -> Path:
    """Where verified downloads wait, named by their SHA-256 (``<morph cache>/downloads/sha256``)."""
    return cache_dir("downloads", "sha256", create=create)


def verify_pinned_files(folder: str | os.PathLike, files: Iterable[PinnedFile], digests: bool = False) -> list[str]:
    """The paths of ``files`` that ``folder`` lacks or holds with another size (and, with ``digests``,
    another SHA-256); empty when the folder is complete."""
    folder = Path(folder)
    bad = []
    for item in files:
        path = folder / item.path
        if not path.is_file() or path.stat().st_size != item.size or (digests and file_sha256(path) != item.sha256):
            bad.append(item.path)
    return bad


def _download(url: str, item: PinnedFile, blobs: Path, hint: str, bar) -> Path:
    """The verified blob of ``item``, downloaded (or resumed) from ``url`` when it is not there yet."""
    blob = blobs / item.sha256
    if blob.is_file() and blob.stat().st_size == item.size:
        bar.update(item.size)
        return blob
    partial = blob.with_name(f"{item.sha256}.incomplete")
    have = partial.stat().st_size if partial.is_file() else 0
    if have >= item.size:
        partial.unlink()  # complete but never verified, or longer than it should be: start again
        have = 0
    request = urllib.request.Request(url, headers={"Range": f"bytes={have}-"} if have else {})
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            resumed = have and getattr(response, "status", None) == 206
            bar.update(have if resumed else 0)
            with open(partial, "ab" if resumed else "wb") as out:
                for chunk in iter(lambda: response.read(_CHUNK), b""):
                    out.write(chunk)
                    bar.update(len(chunk))
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", None) or exc
        raise PriorFileError(f"could not download {url} ({reason}); check the network, or {hint}") from exc
    actual = file_sha256(partial)
    if actual != item.sha256:
        partial.unlink()
        raise PriorFileError(f"sha256 mismatch for {url}: expected {item.sha256}, got {actual}; the server sent "
                             f"another file (a moved commit, a Git LFS pointer or a damaged download). Nothing was "
                             f"kept; try again, or {hint}")
    os.replace(partial, blob)
    return blob


def _link_or_copy(source: Path, destination: Path) -> None:
    try:
        os.link(source, destination)
    except OSError:  # another file system (--dest elsewhere) or no hard links: copy
        shutil.copyfile(source, destination)


def fetch_pinned_files(files: list[PinnedFile], base_url: str, target: str | os.PathLike, kind: FolderKind,
                       what: str, hint: str, record: dict | None = None, progress: bool | None = None) -> Path:
    """Download ``files`` from ``base_url`` into ``target`` (see the module doc); returns ``target``.

    ``kind``: the owned-folder kind of a fetched target (only such a folder is ever replaced).
    ``what``: the data in words (``MakeHuman assets 8cf9645``); ``hint``: what a user can do instead
    (where to download it by hand and which variable to set), both for one-line errors.
    ``record``: extra fields for the target's ``.morph-fetch.json``.
    """
    from tqdm.auto import tqdm

    target = Path(target).expanduser()
    if target.is_dir() and (target / FETCH_RECORD).is_file() and not verify_pinned_files(target, files):
        return target
    try:
        check_replaceable(target, kind)  # a folder morph did not fetch: refused before any download
    except OutputExistsError:
        raise OutputExistsError(f"{target} exists and is not a folder morph fetched (it has no .morph-folder marker "
                                f"of a {kind.what}, or files a fetch does not write); it is kept: move it away, or "
                                f"fetch into another --dest") from None
    if offline():
        raise PriorFileError(f"cannot download {what}: downloads are off (HF_HUB_OFFLINE=1); {hint}")
    base_url = base_url.rstrip("/")
    created = [folder for folder in (blob_folder(), *blob_folder().parents) if not folder.exists()]
    blobs = blob_folder(create=True)
    done = False
    try:
        with replace_folder(target, kind, overwrite=True, command=f"morph (fetching {what})",
                            expected_bytes=sum(item.size for item in files)) as staging, \
                tqdm(total=sum(item.size for item in files), unit="B", unit_scale=True, leave=False,
                     desc=f"downloading {what}", disable=None if progress is None else not progress) as bar:
            for item in files:
                blob = _download(f"{base_url}/{item.path}", item, blobs, hint, bar)
                destination = staging / item.path
                destination.parent.mkdir(parents=True, exist_ok=True)
                _link_or_copy(blob, destination)
            write_json(staging / FETCH_RECORD, {"source": base_url, "files": len(files), **(record or {})})
        done = True
        for item in files:  # in place now; until then a failed fetch keeps them for the next one
            (blobs / item.sha256).unlink(missing_ok=True)
    finally:
        if not done:
            for folder in created:  # deepest first: a fetch that got nothing leaves no empty cache folder
                try:
                    folder.rmdir()
                except OSError:
                    break
    return target
