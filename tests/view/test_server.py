"""Server behaviour a user expects: local by default, the port asked for or a clear error, Ctrl-C stops it."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time

import pytest

from morph.errors import MorphError

from .conftest import free_port


def test_binds_to_this_machine_by_default_on_the_port_asked(server):
    assert server.get_host() == "127.0.0.1"
    from morph.view.server import server_url

    assert server_url(server) == f"http://127.0.0.1:{server.get_port()}/"


def test_a_taken_port_is_an_error_naming_it_and_the_fix():
    from morph.view.server import start_server

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(MorphError, match=rf"port {port} .*in use.*--port"):
            start_server(port=port)


@pytest.mark.slow
def test_morph_view_prints_the_url_and_ctrl_c_closes_it_cleanly(tmp_path):
    (tmp_path / "starting").mkdir()
    (tmp_path / "starting" / "config.yaml").write_text("run: {prompt: a house}\n")
    port = free_port()
    process = subprocess.Popen([sys.executable, "-c", "from morph_cli.app import main; main()", "view",
                                str(tmp_path / "starting"), "--port", str(port)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline, seen = time.monotonic() + 60, ""
        while "Ctrl-C" not in seen and time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            seen += line
        assert f"morph view: http://127.0.0.1:{port}/" in seen, seen
        process.send_signal(signal.SIGINT)
        rest, _ = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 0, seen + rest
    assert "viewer stopped" in rest and "Traceback" not in rest
    with socket.socket() as again:  # the port is free again
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        again.bind(("127.0.0.1", port))


def test_run_view_with_a_taken_port_fails_before_running(monkeypatch, capsys, tmp_path):
    from morph.registry import register_plugin, unregister_plugin
    from morph.testing.fakes import FakeDiffusionPrior
    from morph.testing.tiny_prior import TinyPrior
    from tests.cli.test_run_cli import morph

    register_plugin("geometry", TinyPrior)
    register_plugin("diffusion", FakeDiffusionPrior)
    try:
        with socket.socket() as taken:
            taken.bind(("127.0.0.1", 0))
            taken.listen()
            port = taken.getsockname()[1]
            code = morph(monkeypatch, "run", "--geom", "tiny", "--diffusion", "fake", "-p", "a house", "-n", "2",
                         "-o", str(tmp_path / "run"), "--view", "--port", str(port))
    finally:
        unregister_plugin("geometry", TinyPrior.name)
        unregister_plugin("diffusion", FakeDiffusionPrior.name)
    assert code == 1
    assert f"port {port}" in " ".join(capsys.readouterr().err.split())
    assert not (tmp_path / "run").exists()
