"""Benchmarks (speed is measured here, never asserted in tests). ``casadi-rmpc bench`` runs them."""

from __future__ import annotations

import os
import platform


def run_all(fast: bool = False, only=None) -> dict:
    """Every benchmark (``only``: those names) in one process; the machine it ran on beside them."""
    import sys

    from casadi_rmpc.errors import InvalidArgumentError

    from . import (
        bench_adaptive,
        bench_campaign,
        bench_catch,
        bench_codegen,
        bench_df,
        bench_export,
        bench_families,
        bench_icl,
        bench_leader_follower,
        bench_lipschitz,
        bench_loop_stalls,
        bench_lpv,
        bench_lti,
        bench_mhe,
        bench_nmpc,
        bench_scale,
        bench_sets,
        bench_trajopt,
    )

    out = {"machine": machine(), "fast": fast}
    parts = (("sets", bench_sets), ("lti_mpc", bench_lti), ("lpv_mpc", bench_lpv), ("campaign", bench_campaign),
             ("codegen_runtime", bench_codegen), ("trajopt_swingup", bench_trajopt),
             ("adaptive_ch6", bench_adaptive), ("icl_ch8", bench_icl), ("lipschitz_ch5", bench_lipschitz),
             ("catch_ch9", bench_catch), ("leader_follower_ch10", bench_leader_follower), ("nmpc", bench_nmpc),
             ("ampyc_families", bench_families), ("embedded_export", bench_export), ("sets_at_scale", bench_scale),
             ("df_at_scale", bench_df), ("mhe_rti", bench_mhe),
             ("loop_stalls", bench_loop_stalls))
    if only:
        unknown = sorted(set(only) - {name for name, _ in parts})
        if unknown:
            raise InvalidArgumentError(f"unknown benchmark(s) {unknown}; known: {[name for name, _ in parts]}")
        parts = tuple((name, mod) for name, mod in parts if name in only)
    for i, (name, mod) in enumerate(parts, start=1):
        print(f"[bench {i}/{len(parts)}] {name}: {(mod.__doc__ or '').strip().splitlines()[0]}", file=sys.stderr,
              flush=True)
        out[name] = _no_dangling_paths(mod.run(fast))
    out["machine"]["load_after"] = _load()
    return out


def _load():
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:  # pragma: no cover - not on every platform
        return None


def machine() -> dict:
    """What the numbers were measured on: cores, load averages (1, 5, 15 min), the versions that
    set the speed (Python, CasADi with its bundled DAQP/IPOPT, numpy, MuJoCo), the processor."""
    import casadi
    import numpy

    try:
        import mujoco

        mj = mujoco.__version__
    except ImportError:
        mj = None
    return {"python": platform.python_version(), "processor": platform.processor() or platform.machine(),
            "platform": platform.platform(), "cores": os.cpu_count(), "load_before": _load(),
            "casadi": casadi.__version__, "numpy": numpy.__version__, "mujoco": mj}


def _no_dangling_paths(obj):
    """Library paths in a benchmark's results point into temporary folders that are gone when the
    JSON is read: keep the file name only."""
    if isinstance(obj, dict):
        return {k: _no_dangling_paths(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_no_dangling_paths(v) for v in obj]
    if isinstance(obj, str) and os.path.isabs(obj) and not os.path.exists(obj):
        return os.path.basename(obj)
    return obj
