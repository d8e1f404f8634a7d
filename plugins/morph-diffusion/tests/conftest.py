"""Fixtures: the tiny models of `morph dev tiny-models`, written once per session, and priors on them."""

from __future__ import annotations

import pytest
import torch

from morph_diffusion.tiny import TinyModels, write_tiny_models


@pytest.fixture(scope="session")
def tiny_models(tmp_path_factory) -> TinyModels:
    return write_tiny_models(tmp_path_factory.mktemp("diffusion") / "tiny")


@pytest.fixture(scope="session")
def sd15_prior(tiny_models):
    from morph_diffusion.sd15 import SD15Prior

    return SD15Prior(SD15Prior.Config(model=str(tiny_models.sd15), device="cpu"))


@pytest.fixture(scope="session")
def mvdream_prior(tiny_models):
    from morph_diffusion.mvdream import MVDreamPrior

    return MVDreamPrior(MVDreamPrior.Config(**tiny_models.overrides()["mvdream"], device="cpu"))


@pytest.fixture(scope="session")
def noisy_latents() -> torch.Tensor:
    """[4, 4, 8, 8] latents of the tiny models' size (64 px / 8)."""
    return torch.randn(4, 4, 8, 8, generator=torch.Generator().manual_seed(0))
