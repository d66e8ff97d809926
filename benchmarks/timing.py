"""Timing helpers of the benchmarks: medians with spread, never a single measurement."""

from __future__ import annotations

from casadi_rmpc.timing import time_calls

__all__ = ["measure", "campaign_walls"]


def campaign_walls(task, seeds, workers=(1, 2)) -> dict:
    """Wall time of ``run_campaign(task, seeds)`` per worker count (the same task and seeds);
    a run that raises fails the benchmark."""
    import time

    from casadi_rmpc.experiments.montecarlo import run_campaign

    walls = {}
    for w in workers:
        t = time.perf_counter()
        res = run_campaign(task, list(seeds), workers=w, progress=False)
        walls[f"workers={w}"] = time.perf_counter() - t
        assert not res.failures, res.failures
    return walls


def measure(fn, repeat: int = 20, warmup: int = 1) -> dict:
    """``fn()`` timed ``repeat`` times after ``warmup`` calls (casadi_rmpc.timing.time_calls)."""
    return {**time_calls(fn, repeat=repeat, warmup=warmup), "repeat": repeat}
