"""Per-step solve latency of the LTI robust MPCs on P-2.25 (median, p99) for N = 3, 5, 10,
the cost of building each declaration once, and QP sizes. Solvers compared in one run."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc.formulations import disturbance_feedback_mpc, rigid_tube_mpc, shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.solvers import QPSolver

BUILD = {
    "shrinking_tube": lambda p, K, N: shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
    "rigid_tube": lambda p, K, N: rigid_tube_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
    "disturbance_feedback": lambda p, K, N: disturbance_feedback_mpc(p.system, K, p.W, p.X, p.U, N=N, Q=p.Q, R=p.R),
}


def run(fast: bool = False) -> dict:
    p = p2_25()
    K, _ = p.system.lqr(p.Q, p.R)
    xs = np.random.default_rng(0).uniform(-6, 6, size=(20 if fast else 200, 2))
    out = {}
    for N in ((3, 5) if fast else (3, 5, 10)):
        for name, build in BUILD.items():
            t = time.perf_counter()
            d = build(p, K, N)
            build_s = time.perf_counter() - t
            entry = {"declaration_build_s": build_s, "size": d.size(), "plugins": {}}
            plugins = ["daqp", "osqp", "highs"] if not (name == "disturbance_feedback" and N == 10) else ["osqp", "highs"]
            for plugin in plugins:
                s = QPSolver(d, plugin, fallback=None)
                sols, wall = [], []
                for x in xs:  # per step in Python: the whole solve() call, packing and checks included
                    t0 = time.perf_counter()
                    sols.append(s.solve(x))
                    wall.append(time.perf_counter() - t0)
                t = np.array([x.solve_time_s for x in sols])
                wall = np.array(wall)
                entry["plugins"][plugin] = {"median_us": float(np.median(wall) * 1e6),
                                            "p99_us": float(np.percentile(wall, 99) * 1e6),
                                            "solver_call_median_us": float(np.median(t) * 1e6),
                                            "optimal": sum(x.success for x in sols), "samples": len(sols)}
            base = entry["plugins"]["highs"]["median_us"]
            for v in entry["plugins"].values():
                v["speedup_vs_highs"] = base / v["median_us"]
            out[f"{name}_N{N}"] = entry
    return out
