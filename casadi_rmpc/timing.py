"""Wall-clock timing with medians and spread: the one timer of the package, benchmarks and scenarios."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["time_calls", "stats", "stats_us"]


def stats(samples_s) -> dict:
    """Median, p10, p90, p99 and max (seconds) of timing samples, and their count."""
    s = np.asarray(samples_s, float)
    if s.size == 0:
        return {"median_s": None, "p10_s": None, "p90_s": None, "p99_s": None, "max_s": None, "samples": 0}
    return {"median_s": float(np.median(s)), "p10_s": float(np.percentile(s, 10)),
            "p90_s": float(np.percentile(s, 90)), "p99_s": float(np.percentile(s, 99)),
            "max_s": float(s.max()), "samples": int(s.size)}


def time_calls(fn, inputs=None, *, repeat: int | None = None, warmup: int = 0) -> dict:
    """Time ``fn(x)`` for every x of ``inputs`` (or ``fn()`` ``repeat`` times) after ``warmup``
    untimed calls; returns ``stats`` of the per-call wall times."""
    calls = [(x,) for x in inputs] if inputs is not None else [()] * int(repeat or 1)
    for args in calls[:warmup] if inputs is not None else [()] * warmup:
        fn(*args)
    samples = []
    for args in calls:
        t = time.perf_counter()
        fn(*args)
        samples.append(time.perf_counter() - t)
    return stats(samples)


def stats_us(samples_s) -> dict:
    """Median and p99 in microseconds of timing samples in seconds, and their count (the
    ``{median, p99}`` latency entries of results.json)."""
    s = np.asarray(samples_s, float) * 1e6
    return {"median": float(np.median(s)), "p99": float(np.percentile(s, 99)), "samples": int(s.size)}
