"""The viser server behind ``morph view``: bound where asked, on the port asked, stopped cleanly.

viser quietly moves to the next port when the one asked for is taken; a user who typed
``--port 8080`` (or shared that URL) wants an error instead, so the port is checked here first.
viser is an optional dependency (``pip install morph[view]``): it is imported only when a viewer
starts, so ``morph --help`` and runs without ``--view`` never load it.
"""

from __future__ import annotations

import contextlib
import errno
import socket
import time
from typing import Any, Iterator

from ..errors import MissingDependencyError, ServiceError, UsageError

__all__ = ["import_viser", "start_server", "serve_until_interrupted", "stopped_on_exit", "wait_forever", "server_url", "DEFAULT_HOST", "DEFAULT_PORT"]

DEFAULT_HOST = "127.0.0.1"  # only this machine; --host 0.0.0.0 shares the viewer on the network
DEFAULT_PORT = 8080


def import_viser():
    """The ``viser`` module, or a MorphError with the install command."""
    try:
        import viser
    except ImportError as exc:
        raise MissingDependencyError(f"the viewer needs the viser package ({exc}); install it with "
                         f"`pip install 'morph[view]'` (or `pip install -r requirements.txt`)") from exc
    return viser


def _check_port_free(host: str, port: int) -> None:
    if not 0 < port < 65536:
        raise UsageError(f"--port {port} is not a TCP port; choose one in 1..65535 (e.g. --port {DEFAULT_PORT})")
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as probe:
        # the same option the server sets, so a port left in TIME_WAIT by a viewer just closed is free
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno in (errno.EADDRINUSE, errno.EACCES):
                raise ServiceError(f"port {port} on {host} is already in use (or not allowed); stop what is using "
                                 f"it or choose another with --port, e.g. --port {port + 1}") from exc
            raise ServiceError(f"cannot listen on {host}:{port} ({exc.strerror}); check --host") from exc


def server_url(server: Any) -> str:
    host = server.get_host()
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    return f"http://{shown}:{server.get_port()}/"


def start_server(host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, label: str = "morph") -> Any:
    """A started ``viser.ViserServer`` on exactly ``host:port`` (z-up, as morph's world frame)."""
    viser = import_viser()
    _check_port_free(host, port)
    server = viser.ViserServer(host=host, port=port, label=label, verbose=False)
    if server.get_port() != port:  # lost a race for the port between the check and the bind
        server.stop()
        raise ServiceError(f"port {port} on {host} was taken while the viewer started; choose another with --port")
    server.scene.set_up_direction("+z")
    return server


def serve_until_interrupted(server: Any, poll_s: float = 0.5) -> None:
    """Block until Ctrl-C, then stop the server (its threads and port) and return normally."""
    with stopped_on_exit(server):
        wait_forever(poll_s)


@contextlib.contextmanager
def stopped_on_exit(server: Any) -> Iterator[Any]:
    """Stop ``server`` when the block ends; a Ctrl-C inside the block is the normal way out, not an error."""
    try:
        yield server
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


def wait_forever(poll_s: float = 0.5) -> None:
    while True:
        time.sleep(poll_s)
