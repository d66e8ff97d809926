"""Benchmarks (speed is measured here, never asserted in tests). ``casadi-rmpc bench`` runs them."""

from __future__ import annotations

import platform


def run_all(fast: bool = False) -> dict:
    from . import bench_adaptive, bench_campaign, bench_catch, bench_icl, bench_leader_follower, bench_lipschitz, bench_codegen, bench_lpv, bench_lti, bench_nmpc, bench_sets, bench_trajopt

    import sys

    out = {"machine": {"python": platform.python_version(), "processor": platform.processor() or platform.machine()},
           "fast": fast}
    parts = (("sets", bench_sets), ("lti_mpc", bench_lti), ("lpv_mpc", bench_lpv), ("campaign", bench_campaign),
             ("codegen_runtime", bench_codegen), ("trajopt_swingup", bench_trajopt),
             ("adaptive_ch6", bench_adaptive), ("icl_ch8", bench_icl), ("lipschitz_ch5", bench_lipschitz),
             ("catch_ch9", bench_catch), ("leader_follower_ch10", bench_leader_follower), ("nmpc", bench_nmpc))
    for i, (name, mod) in enumerate(parts, start=1):
        print(f"[bench {i}/{len(parts)}] {name}: {(mod.__doc__ or '').strip().splitlines()[0]}", file=sys.stderr,
              flush=True)
        out[name] = mod.run(fast)
    return out
