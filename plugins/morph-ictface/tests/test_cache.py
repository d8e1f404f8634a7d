"""The converted prior is cached in the morph cache, keyed by the source files and identity count."""

from __future__ import annotations

import os

import torch

from morph.prior import load_prior
from morph_ictface import ICTFacePrior
from morph_ictface.cache import cached_prior_path
from morph_ictface.testing import reduced_folder


def _load(folder, **config):
    config.setdefault("submeshes", ["face", "head_neck"])
    return ICTFacePrior(ICTFacePrior.Config(path=str(folder), num_identities=2, **config))


def test_first_load_converts_into_the_cache_and_later_loads_read_it(facekit_dir, tmp_path, monkeypatch):
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    cold = _load(folder)
    assert cold.cache_path.parent == tmp_path / "cache" / "priors" and cold.cache_path.is_file()
    written = cold.cache_path.stat().st_mtime_ns
    warm = _load(folder, submeshes=["all"])  # another selection reuses the same cached file
    assert warm.cache_path == cold.cache_path and warm.cache_path.stat().st_mtime_ns == written
    coeffs = torch.tensor([[1.5, -2.0]])
    assert torch.allclose(warm.vertices(coeffs)[:, :11248], cold.vertices(coeffs), atol=1e-6)
    assert load_prior(cold.cache_path).num_vertices == 26719
    assert warm.version != cold.version  # the version names the selection too
    assert _load(folder).version == cold.version


def test_the_key_follows_the_source_files_and_identity_count(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    key = cached_prior_path(folder, 2)
    assert cached_prior_path(folder, 2) == key
    assert cached_prior_path(folder, 1) != key
    indices = folder / "vertex_indices.json"  # a real file here, not a link
    stat = indices.stat()
    os.utime(indices, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    assert cached_prior_path(folder, 2) != key


def test_rebuild_converts_again(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    first = _load(folder).cache_path.stat().st_mtime_ns
    rebuilt = _load(folder, rebuild=True)
    assert rebuilt.cache_path.stat().st_mtime_ns > first


def test_a_damaged_cache_file_is_rebuilt(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel")
    path = _load(folder).cache_path
    path.write_bytes(path.read_bytes()[:1000])
    assert _load(folder).topology.num_vertices == 11248
    assert load_prior(path).num_coefficients == 2


def test_identity_count_is_explicit(facekit_dir, tmp_path):
    folder = reduced_folder(facekit_dir, tmp_path / "FaceXModel", num_identities=3)
    prior = _load(folder)
    assert prior.num_coefficients == 2 and prior.bounds[0].shape == (2,)
