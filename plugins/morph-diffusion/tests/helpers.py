"""Small helpers shared by the diffusion plugin tests."""

from __future__ import annotations

import torch

from morph.testing.diffusion import orbit_views


def predict(prior, latents: torch.Tensor, prompt: str = "a wooden chair", t: int = 500, cameras=None):
    """Both CFG branches for one timestep, as float32 CPU tensors."""
    embedding = prior.encode_prompt(prompt, "blurry")
    if cameras is None and prior.num_views > 1:
        cameras = orbit_views(latents.shape[0])
    out = prior.predict_noise(latents, torch.full((latents.shape[0],), t), embedding, cameras)
    return out.uncond.float(), out.cond.float()


def run_cli(*args: str):
    """Invoke the morph Typer app in-process; returns typer's Result."""
    from typer.testing import CliRunner

    from morph_cli.app import app

    return CliRunner().invoke(app, [str(a) for a in args])
