"""Timing helpers: medians with spread, never a single measurement."""

from __future__ import annotations

import time

import numpy as np


def measure(fn, repeat: int = 20, warmup: int = 1) -> dict:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    s = np.array(samples)
    return {"median_s": float(np.median(s)), "p10_s": float(np.percentile(s, 10)),
            "p90_s": float(np.percentile(s, 90)), "p99_s": float(np.percentile(s, 99)),
            "max_s": float(s.max()), "repeat": repeat}
