"""The self-contained C export: per step in C without Python (the exported example, 5 passes over
the states) against the same real-time backend called from Python on the same states, in this
process; the Cortex-M4F flash and RAM of each folder.

Goals (issue 27): Ch. 3 bank from cold states <= 1 ms, DF <= 70 µs, catch QP <= 20 µs; the
Ch. 3 bank (five horizons) in <= 64 KiB flash and <= 16 KiB RAM. Issue 39: Algorithm 1's Python
step (ShrinkingHorizonController on the real-time backend, with its least-norm reconstruction)
<= 60 µs, against its exported C step on the same episodes."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import kendama as kd
from casadi_rmpc.codegen import compile_solver, cortex_m4_report, export, verify_export
from casadi_rmpc.formulations import disturbance_feedback_mpc, rigid_tube_mpc, shrinking_tube_mpc, simple_robust_mpc
from casadi_rmpc.formulations.problems import K_CH3, p2_25, p2_54
from casadi_rmpc.sets import Box
from casadi_rmpc.solvers import SolverBank
from casadi_rmpc.timing import stats_us


def _controllers(n: int) -> dict:
    """name -> (what, states): P-2.25's tubes on ±9, the Ch. 3 bank of P-2.54 on ±9, the catch
    QP around ê_0."""
    rng = np.random.default_rng(0)
    p = p2_25()
    K, _ = p.system.lqr(p.Q, p.R)
    box = rng.uniform(-9, 9, (n, 2))
    q = p2_54()
    design = kd.design_catch(Box(-0.052 * np.ones(2), 0.052 * np.ones(2)))
    lo, hi = design.E_tr.bounds()
    return {
        "shrinking_tube_N5": (shrinking_tube_mpc(p.system, K, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R), box),
        "rigid_tube_N5": (rigid_tube_mpc(p.system, K, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R), box),
        "disturbance_feedback_N5": (disturbance_feedback_mpc(p.system, K, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R), box),
        "ch3_bank_N5": (simple_robust_mpc(q.system, K_CH3, q.W, q.X, q.U, N=5, Q=q.Q, R=q.R).bank, box),
        "catch_qp": (kd.catch_declaration(design), design.e0_hat + rng.uniform(-1, 1, (n, 2)) * (hi - lo) / 2),
    }


def _python_step_us(what, states, build_dir) -> dict:
    """The real-time backend from Python on the same states in the same order (cold start)."""
    decls = list(what) if not hasattr(what, "n_z") else [what]
    bank = SolverBank([compile_solver(d, build_dir, fallback=None) for d in decls])
    for s in bank:
        s.reset()
    times = []
    for x in states:
        t = time.perf_counter()
        bank.solve(x) if len(bank) > 1 else bank[0].solve(x)
        times.append(time.perf_counter() - t)
    return stats_us(times)


def _algorithm1(tmp: Path, fast: bool) -> dict:
    """Algorithm 1 on P-2.54 (N = 3) over S4.5.1's export episodes, where the backup (4.15) runs:
    the Python controller per step (passes interleaved, the first one a warm-up) and the export's
    C step on the same episodes."""
    from casadi_rmpc.formulations import algorithm1, disturbance_reconstruction
    from casadi_rmpc.formulations.problems import K_CH4
    from casadi_rmpc.runtime import ShrinkingHorizonController
    from casadi_rmpc.scenarios.s4_5_1_alg1_vs_tube15 import export_episodes

    q = p2_54()
    a = algorithm1(q.system, K_CH4, q.W, q.X, q.U, N=3, Q=q.Q, R=q.R)
    build = tmp / "alg1_solvers"
    ctl = ShrinkingHorizonController([compile_solver(d, build, fallback=None) for d in a.declarations], q.system, q.W,
                                     reconstruction=compile_solver(disturbance_reconstruction(q.system, q.W), build,
                                                                   fallback=None))
    episodes = export_episodes(20 if fast else 60, seed=3)
    times = []
    for rep in range(3 if fast else 10):
        for ep in episodes:
            ctl.reset()
            for x in ep:
                t = time.perf_counter()
                ctl(x)
                if rep:
                    times.append(time.perf_counter() - t)
    folder = export(ctl, tmp, "algorithm1_N3", states=episodes)
    host = verify_export(folder, single=False)
    py = stats_us(times)
    return {"python_step_us": py, "c_step_us": host["step_us"], "status_mismatches": host["status_mismatches"],
            "horizon_mismatches": host["horizon_mismatches"],
            "python_over_c_median": py["median"] / max(host["step_us"]["median"], 1e-9), "goal_python_us": 60.0,
            "cortex_m4": cortex_m4_report(folder)}


def run(fast: bool = False) -> dict:
    n = 100 if fast else 1000
    out = {"states": n, "controllers": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (what, states) in _controllers(n).items():
            folder = export(what, tmp, name, states=states)
            host = verify_export(folder)
            py = _python_step_us(what, states, Path(tmp) / ".reference")
            m4 = cortex_m4_report(folder)  # None without the tools (codegen.cortex_m4.toolchain says why)
            out["controllers"][name] = {
                "c_step_us": host["step_us"], "c_solved_step_us": host["solved_step_us"], "python_step_us": py,
                "python_over_c_median": py["median"] / max(host["step_us"]["median"], 1e-9),
                "status_mismatches": host["status_mismatches"], "max_abs_diff": host["max_abs_diff"],
                "allocations_after_init": host["allocations_after_init"], "float": host.get("single"),
                "cortex_m4": m4}
        out["algorithm1"] = _algorithm1(Path(tmp), fast)
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run("--fast" in sys.argv), indent=1))
