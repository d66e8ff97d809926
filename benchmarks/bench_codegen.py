"""Compiled solvers and the runtime: per-step latency (interpreted, compiled from Python, C harness),
memory growth over many compiled calls, a paced 100 Hz loop, MuJoCo loop throughput."""

from __future__ import annotations

import os
import tempfile
import time

from casadi_rmpc.codegen import compile_casadi_solver, compile_solver
from casadi_rmpc.experiments.codegen_check import codegen_report
from casadi_rmpc.formulations import disturbance_feedback_mpc, shrinking_tube_mpc
from casadi_rmpc.formulations.problems import p2_25
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, ShiftedPlanFallback, run_loop


def _rss_kib() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024


def run(fast: bool = False) -> dict:
    p = p2_25()
    K, _ = p.system.lqr(p.Q, p.R)
    decls = {"shrinking_tube_N5": shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R),
             "disturbance_feedback_N5": disturbance_feedback_mpc(p.system, K, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R)}
    out = {"latency": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, d in decls.items():
            out["latency"][name] = codegen_report(name, d, tmp, samples=100 if fast else 1000, lim=9.0,
                                                  harness_cases=50 if fast else 200, repeats=5 if fast else 20)
        solver = compile_casadi_solver(decls["shrinking_tube_N5"], tmp)
        calls = 20_000 if fast else 1_000_000
        p_vec = decls["shrinking_tube_N5"].pack([1.0, 1.0])
        solver.solve_packed(p_vec)
        before = _rss_kib()
        t = time.perf_counter()
        for _ in range(calls):  # the whole public path: packed parameters in, a Solution out
            solver.solve_packed(p_vec)
        dt = time.perf_counter() - t
        out["memory"] = {"calls": calls, "rss_growth_kib": _rss_kib() - before, "seconds": dt,
                         "goal": "< 1024 KiB growth over 1e6 calls (F6)"}
        # the same for the warm-started backend, alternating between two states so that every
        # call changes the data and the working set
        d_df = decls["disturbance_feedback_N5"]
        warm = compile_solver(d_df, tmp)
        packed = [d_df.pack([1.0, 1.0]), d_df.pack([-3.0, 0.5])]
        warm.solve_packed(packed[0])
        before = _rss_kib()
        t = time.perf_counter()
        for i in range(calls):
            warm.solve_packed(packed[i & 1])
        dt = time.perf_counter() - t
        out["memory_warm_daqp"] = {"calls": calls, "rss_growth_kib": _rss_kib() - before, "seconds": dt,
                                   "formulation": "disturbance feedback, P-2.25, N = 5"}
        steps = 500 if fast else 10_000
        ctrl = MPCController(solver, fallback=ShiftedPlanFallback(K, p.U, shift="tube"))
        res = run_loop(ctrl, LinearPlant(p.system, p.W, "uniform", seed=0), steps, 0.01, paced=True, x0=[2.0, 0.0])
        out["paced_100hz"] = {"steps": steps, "deadline_misses": res.deadline_misses, "fallbacks": len(res.faults),
                              **res.latency_stats()}
    try:
        from casadi_rmpc.scenarios.flagship_ch3_mujoco import make_plant
    except ImportError:  # pragma: no cover
        return out
    plant = make_plant(0, 1.9)
    plant.reset([0.0, 0.0])
    n = 2_000 if fast else 50_000
    t = time.perf_counter()
    for _ in range(n):
        plant.step([0.0])
    out["mujoco_steps_per_s"] = n / (time.perf_counter() - t)
    return out
