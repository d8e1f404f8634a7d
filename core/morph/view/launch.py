"""What ``morph view PATH`` shows: a batch folder's gallery, a run folder's viewer, an animation
folder's player, or a notice."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from ..animation.animate import ANIMATION_MARKER
from ..errors import RunFolderError, UsageError
from ..run.folder import RUN_MARKER
from .gallery import Gallery, is_batch_folder
from .run_view import RunView
from .server import DEFAULT_HOST, DEFAULT_PORT, server_url, start_server, stopped_on_exit, wait_forever

__all__ = ["check_viewable", "open_path", "view"]


def check_viewable(path: Path) -> None:
    """``MorphError`` unless ``path`` is a folder ``morph view`` can show (checked before a server starts)."""
    if not path.exists():
        raise RunFolderError(f"{path} does not exist; `morph view` takes a run folder, an animation folder or a "
                         f"batch folder (with index.jsonl)")
    if not path.is_dir():
        raise RunFolderError(f"{path} is not a folder; `morph view` takes a run folder, an animation folder or a "
                         f"batch folder (with index.jsonl)")
    if is_batch_folder(path) or any((path / name).is_file() for name in (RUN_MARKER, ANIMATION_MARKER,
                                                                           "coefficients.json", "config.yaml")):
        return
    raise RunFolderError(f"{path} is neither a morph run folder nor a batch folder (no config.yaml, "
                     f"coefficients.json or index.jsonl)")


def open_path(server: Any, path: str | Path, components: int = 10) -> Any:
    """Show ``path`` on ``server``: ``Gallery`` for a batch folder, ``AnimationView`` for an animation
    folder (``morph animate``), ``RunView`` for a run folder.

    A run folder that holds no shape yet (no ``coefficients.json``: the run is still optimising)
    gets a read-only notice in the panel rather than an error, so a viewer can be left open on it.
    """
    path = Path(path)
    check_viewable(path)
    if is_batch_folder(path):
        return Gallery(server, path, components)
    if (path / ANIMATION_MARKER).is_file():
        from .animation_view import AnimationView

        return AnimationView(server, path)
    if not (path / RUN_MARKER).is_file() and not (path / "coefficients.json").is_file():
        return server.gui.add_markdown(
            f"**Read-only:** `{path}` is an incomplete run (no `{RUN_MARKER}`, no shape written yet). Watch a run "
            f"live with `morph run --view`, or finish it with `morph run --resume -o {path}`.")
    return RunView(server, path, components)


def view(path: str | Path, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, components: int = 10,
         announce: Callable[[str], None] = print) -> None:
    """Serve ``path`` until Ctrl-C (``morph view``)."""
    if components < 0:
        raise UsageError(f"--components {components} must be 0 or more")
    check_viewable(Path(path))  # before a server (and its port) is started
    server = start_server(host, port, label=f"morph · {Path(path).name}")
    with stopped_on_exit(server):  # Ctrl-C at any point from here on closes the viewer cleanly
        shown = open_path(server, path, components)
        if isinstance(shown, RunView) and shown.read_only:
            announce(f"{path} is incomplete (no {RUN_MARKER}): opened read-only")
        announce(f"morph view: {server_url(server)}  (Ctrl-C to stop)")
        wait_forever()
    announce("viewer stopped")
