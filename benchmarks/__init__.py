"""Benchmarks (speed is measured here, never asserted in tests). ``casadi-rmpc bench`` runs them."""

from __future__ import annotations

import platform


def run_all(fast: bool = False) -> dict:
    from . import bench_campaign, bench_codegen, bench_lpv, bench_lti, bench_sets, bench_trajopt

    return {
        "machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
        "fast": fast,
        "sets": bench_sets.run(fast),
        "lti_mpc": bench_lti.run(fast),
        "lpv_mpc": bench_lpv.run(fast),
        "campaign": bench_campaign.run(fast),
        "codegen_runtime": bench_codegen.run(fast),
        "trajopt_swingup": bench_trajopt.run(fast),
    }
