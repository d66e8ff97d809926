"""Timing helpers of the benchmarks: medians with spread, never a single measurement."""

from __future__ import annotations

from casadi_rmpc.timing import time_calls

__all__ = ["measure"]


def measure(fn, repeat: int = 20, warmup: int = 1) -> dict:
    """``fn()`` timed ``repeat`` times after ``warmup`` calls (casadi_rmpc.timing.time_calls)."""
    return {**time_calls(fn, repeat=repeat, warmup=warmup), "repeat": repeat}
