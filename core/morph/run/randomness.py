"""Every source of randomness of a run, seeded once and saved whole in checkpoints.

A run draws from two ``torch.Generator`` objects it owns — ``views`` (cameras, lights,
background colours, the textureless coin; always on the CPU so that a seed gives the same views
on every device) and ``noise`` (SDS timesteps and noise, on the run's device) — and, through
library code it does not control (the VAE's ``latent_dist.sample()``, weight initialisation),
from torch's global generators, Python's ``random`` and NumPy's global state. Resuming
bit-identically needs all of them, so :func:`capture` / :func:`restore` cover all of them.
"""

from __future__ import annotations

import contextlib
import random
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch

__all__ = ["RunGenerators", "seed_everything", "capture", "restore", "deterministic_algorithms",
           "wants_determinism"]


@dataclass
class RunGenerators:
    """The run's own generators: ``views`` on the CPU, ``noise`` on the run's device."""

    views: torch.Generator
    noise: torch.Generator

    @classmethod
    def from_seed(cls, seed: int, device: torch.device) -> "RunGenerators":
        views = torch.Generator(device="cpu")
        views.manual_seed(seed)
        noise = torch.Generator(device=device)
        noise.manual_seed(seed + 1)  # distinct streams: views and noise must not be correlated
        return cls(views=views, noise=noise)


def seed_everything(seed: int) -> None:
    """Seed torch (CPU and every CUDA device), Python's ``random`` and NumPy's global state."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _numpy_state() -> dict:
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {"name": name, "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "cached_gaussian": float(cached)}


def _set_numpy_state(state: dict) -> None:
    keys = state["keys"].numpy().astype(np.uint32)
    np.random.set_state((state["name"], keys, state["pos"], state["has_gauss"], state["cached_gaussian"]))


def capture(generators: RunGenerators) -> dict:
    """A checkpointable copy of every random state (tensors, ints and strings only)."""
    return {
        "views": generators.views.get_state(),
        "noise": generators.noise.get_state(),
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "python": _python_state(),
        "numpy": _numpy_state(),
    }


def restore(generators: RunGenerators, state: dict) -> None:
    """Put every random state back as :func:`capture` saw it."""
    generators.views.set_state(state["views"])
    generators.noise.set_state(state["noise"])
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    _set_python_state(state["python"])
    _set_numpy_state(state["numpy"])


def _python_state() -> dict:
    version, internal, gauss = random.getstate()
    return {"version": version, "internal": torch.tensor(internal, dtype=torch.int64),
            "gauss": gauss}


def _set_python_state(state: dict) -> None:
    internal = tuple(int(v) for v in state["internal"].tolist())
    random.setstate((state["version"], internal, state["gauss"]))


def wants_determinism(setting: str, device: torch.device) -> bool:
    """``run.deterministic``: "auto" (on for the CPU, off for CUDA, where it costs speed), "on" or "off"."""
    from ..errors import ConfigError

    # YAML 1.1 reads a bare ``on``/``off`` on the command line as a boolean, which the str field
    # then holds as "True"/"False": accept those spellings too.
    setting = {"true": "on", "false": "off"}.get(str(setting).lower(), setting)
    if setting not in ("auto", "on", "off"):
        raise ConfigError(f"run.deterministic={setting!r} is not one of auto, on, off")
    return setting == "on" or (setting == "auto" and device.type == "cpu")


@contextlib.contextmanager
def deterministic_algorithms(enabled: bool) -> Iterator[None]:
    """Use torch's deterministic kernels inside the block (warning, not failing, where none exists).

    Without torch's NaN-filling of new tensors, which the switch also turns on
    (``torch.utils.deterministic.fill_uninitialized_memory``): it writes every freshly allocated
    tensor once more (about 700 fills and 30 ms of a 256² CPU step, measured by ``morph bench
    run``) to expose reads of uninitialised memory, a debugging aid that changes no result of
    code that reads only what it wrote.
    """
    import torch.utils.deterministic as deterministic

    before = (torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled(),
              deterministic.fill_uninitialized_memory)
    if enabled:
        torch.use_deterministic_algorithms(True, warn_only=True)
        deterministic.fill_uninitialized_memory = False
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(before[0], warn_only=before[1])
        deterministic.fill_uninitialized_memory = before[2]
