"""Timing helpers for benchmarks: lowest and median of repeated runs, CUDA-synchronised."""

from __future__ import annotations

import statistics
import time
from typing import Callable

__all__ = ["measure_ms"]


def _sync() -> None:
    import sys

    torch = sys.modules.get("torch")
    if torch is not None and torch.cuda.is_available():
        torch.cuda.synchronize()


def measure_ms(fn: Callable[[], object], repeats: int = 20, warmup: int = 2) -> dict:
    """Run ``fn`` ``warmup`` + ``repeats`` times; return {"min_ms", "median_ms", "repeats"}."""
    for _ in range(warmup):
        fn()
    _sync()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        _sync()
        samples.append((time.perf_counter() - start) * 1e3)
    return {"min_ms": round(min(samples), 3), "median_ms": round(statistics.median(samples), 3),
            "repeats": repeats}
