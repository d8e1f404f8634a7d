"""``morph bench prior`` runs on any installed geometry plugin and reports the broken ones."""

from __future__ import annotations

import pytest

from morph.bench import prior as bench_prior


@pytest.mark.slow  # three fresh processes import torch
def test_bench_reports_timings_and_skips_what_fails_to_load():
    results = bench_prior.run(quick=True, geometries=["example", "nosuchprior"])
    example = results["example"]
    assert example["status"] == "ok"
    assert example["cold"]["construct_s"] >= 0 and example["warm"]["imports_anny"] is False
    assert set(example["fwd_bwd"]) == {"batch_1", "batch_4"}
    assert example["fwd_bwd"]["batch_1"]["median_ms"] > 0
    assert results["nosuchprior"]["status"] == "skipped"
    assert "no geometry plugin named 'nosuchprior'" in results["nosuchprior"]["error"]
