"""Which CPU kernels still have to be compiled: what the engine announces before a first CPU step."""

from __future__ import annotations

import sys
import textwrap

import pytest

from morph import kernels as kernel_room
from morph.kernels import uncached_kernels


@pytest.mark.skipif(not kernel_room.available("cpu"), reason="numba is not installed")
def test_a_kernel_counts_as_uncached_until_its_first_call(tmp_path, monkeypatch):
    (tmp_path / "fresh_kernels.py").write_text(textwrap.dedent("""
        import numba

        @numba.njit(cache=True)
        def double(x):
            return 2 * x

        @numba.njit(cache=True, inline="always")
        def helper(x):  # compiled into its callers only: never reported
            return x
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fresh_kernels", raising=False)
    assert uncached_kernels(("fresh_kernels",)) == ["fresh_kernels.double"]
    import fresh_kernels

    assert fresh_kernels.double(21) == 42  # compiles and writes the cache
    assert uncached_kernels(("fresh_kernels",)) == []
    assert uncached_kernels() is not None  # the core's own modules are readable too


def test_a_first_cpu_run_says_it_compiles_the_kernels(monkeypatch, capsys):
    from types import SimpleNamespace

    import torch

    from morph.kernels import compile_cache as kernels
    from morph.run import engine

    session = SimpleNamespace(device=torch.device("cpu"))
    monkeypatch.setattr(kernels, "uncached_kernels", lambda: ["hashgrid_cpu._forward_level", "shading_cpu._face_sums"])
    engine._announce_compilation(session)
    assert "compiling 2 CPU kernels with numba before the first step" in capsys.readouterr().err
    monkeypatch.setattr(kernels, "uncached_kernels", lambda: [])
    engine._announce_compilation(session)
    engine._announce_compilation(SimpleNamespace(device=torch.device("cuda")))  # GPU runs compile nothing here
    assert capsys.readouterr().err == ""
