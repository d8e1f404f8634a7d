"""Which CPU kernels still have to be compiled: what the engine announces before a first CPU step."""

from __future__ import annotations

import sys
import textwrap

import pytest

from morph.render import hashgrid_cpu
from morph.render.kernels import uncached_kernels


@pytest.mark.skipif(not hashgrid_cpu.available(), reason="numba is not installed")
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
