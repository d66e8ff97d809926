"""LPV robust MPC on P-2.54: online latency of Ch. 3 (every N_t) and Algorithm 1 (every N_t)
against the polytopic tube baseline, measured in one run, and the offline times of the
terminal set (3.5) and of the bounds (4.27)-(4.31) / (4.33)-(4.37) for N = 3, 5, 7.

Goals (issue 4): online >= 10x faster than the text's Tables 3.1/4.1 (2.6-7.8 ms, 1.9-11.1 ms,
Gurobi) in Python; the LPV maximal RPI set in < 1 s (text: 7.12 s)."""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc.formulations import algorithm1, polytopic_tube_mpc, simple_robust_mpc, tightening_bounds
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.scenarios._lpv import K_CH3, K_CH4, KZ_E09, online_times
from casadi_rmpc.sets import maximal_robust_positive_invariant, minimal_rpi_lpv
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats, time_calls

TEXT_TABLE_3_1 = [0.0026, 0.0023, 0.0038, 0.0056, 0.0078]
TEXT_TABLE_4_1 = [0.0019, 0.0058, 0.0111]


def _latency(solver, xs) -> dict:
    """Median and p90 of the whole solve() call (the scenarios' measure)."""
    return online_times([solver], xs)["N_t=1"]


class _WallClock:
    """A controller's calls timed from outside: the whole step as the loop pays for it."""

    def __init__(self, controller, times: list):
        self.controller, self.times = controller, times

    def reset(self) -> None:
        self.controller.reset()

    def __call__(self, x, deadline_s=None):
        t = time.perf_counter()
        step = self.controller(x, deadline_s)
        self.times.append(time.perf_counter() - t)
        return step


def _per_step(p, bank, alg, work, fast: bool) -> dict:
    """Issue 18's latency goals, measured as a loop sees them: one control step from Python
    (every solve, its certificate, the choice of horizon or the backup), compiled warm DAQP.
    Closed loop from inside each ROA (vertex switching), and the Ch. 3 bank from random states
    (cold working sets, as after a fault)."""
    from casadi_rmpc.codegen import compile_solver
    from casadi_rmpc.plants import LinearPlant
    from casadi_rmpc.runtime import MPCController, ShrinkingHorizonController, simulate
    from casadi_rmpc.solvers import SolverBank

    ch3_bank = SolverBank([compile_solver(d, work) for d in bank.declarations])
    alg_solvers = [compile_solver(d, work) for d in alg.declarations]
    rng = np.random.default_rng(1)
    starts = rng.uniform(-2, 2, size=(4 if fast else 20, 2))
    steps = 10 if fast else 30
    lat = {"ch3": [], "alg1": []}
    for i, x0 in enumerate(starts):
        for name, ctrl in (("ch3", MPCController(ch3_bank)), ("alg1", ShrinkingHorizonController(alg_solvers, p.system, p.W))):
            plant = LinearPlant(p.system.nominal, p.W, "vertex", seed=i, models=p.system.vertex_pairs, model_switching=True)
            simulate(_WallClock(ctrl, lat[name]), plant, x0, steps)
    cold = time_calls(ch3_bank.solve, rng.uniform(-4, 4, size=(50 if fast else 300, 2)))

    def us(st: dict, goal: float) -> dict:
        return {"median_us": st["median_s"] * 1e6, "p90_us": st["p90_s"] * 1e6, "samples": st["samples"], "goal_us": goal}

    return {"ch3_closed_loop_step": us(stats(lat["ch3"]), 450.0),
            "alg1_closed_loop_step": us(stats(lat["alg1"]), 120.0),
            "ch3_all_horizons_random_states": us(cold, 1000.0),
            "loop": f"{len(starts)} starts x {steps} steps, vertex switching, vertex disturbances"}


def run(fast: bool = False) -> dict:
    p = p2_54()
    rng = np.random.default_rng(0)
    xs = rng.uniform(-4, 4, size=(20 if fast else 200, 2))
    out = {"states": "uniform in [-4, 4]^2", "samples": len(xs)}

    t = time.perf_counter()
    res = maximal_robust_positive_invariant(p.system, K_CH3, X=p.X, U=p.U, W=p.W)
    out["lpv_max_rpi_s"] = {"time_s": time.perf_counter() - t, "iterations": res.iterations,
                            "verified": res.is_invariant, "text_s": 7.12, "goal_s": 1.0}

    bank = simple_robust_mpc(p.system, K_CH3, p.W, p.X, p.U, N=5, Q=p.Q, R=p.R, terminal_set=res.set)
    ch3 = {f"N_t={i + 1}": _latency(QPSolver(d), xs) for i, d in enumerate(bank.declarations)}
    for i, (k, v) in enumerate(ch3.items()):
        v["text_s"], v["speedup_vs_text"] = TEXT_TABLE_3_1[i], TEXT_TABLE_3_1[i] / v["median_s"]
    out["ch3"] = ch3
    out["ch3_all_horizons_median_s"] = sum(v["median_s"] for v in ch3.values())
    # the sparse interior-point solver PIQP (interpreted only) on the same bank, same states
    ch3_piqp = {f"N_t={i + 1}": _latency(QPSolver(d, plugin="piqp"), xs) for i, d in enumerate(bank.declarations)}
    out["ch3_piqp"] = ch3_piqp
    out["ch3_best_plugin_per_horizon_median_s"] = sum(min(ch3[k]["median_s"], ch3_piqp[k]["median_s"]) for k in ch3)

    alg = algorithm1(p.system, K_CH4, p.W, p.X, p.U, N=3, Q=p.Q, R=p.R)
    a1 = {f"N_t={i + 1}": _latency(QPSolver(d), xs) for i, d in enumerate(alg.declarations)}
    for i, v in enumerate(a1.values()):
        v["text_s"], v["speedup_vs_text"] = TEXT_TABLE_4_1[i], TEXT_TABLE_4_1[i] / v["median_s"]
    out["alg1"] = a1

    # the warm-started DAQP backend (compiled; H and A set up once) on the same states
    import tempfile

    from casadi_rmpc.codegen import compile_solver

    work = tempfile.mkdtemp(prefix="bench_lpv_")
    ch3_w = {f"N_t={i + 1}": _latency(compile_solver(d, work), xs) for i, d in enumerate(bank.declarations)}
    a1_w = {f"N_t={i + 1}": _latency(compile_solver(d, work), xs) for i, d in enumerate(alg.declarations)}
    for table, text in ((ch3_w, TEXT_TABLE_3_1), (a1_w, TEXT_TABLE_4_1)):
        for i, v in enumerate(table.values()):
            v["text_s"], v["speedup_vs_text"] = text[i], text[i] / v["median_s"]
    out["ch3_warm_daqp"], out["alg1_warm_daqp"] = ch3_w, a1_w
    out["ch3_warm_all_horizons_median_s"] = sum(v["median_s"] for v in ch3_w.values())

    # the baseline, as the scenarios run it (feasibility LP with HiGHS), at a few states
    Z = minimal_rpi_lpv(p.system, KZ_E09, p.W, epsilon=1e-2).set
    tube = {}
    for N in ((1, 2) if fast else (1, 3, 5)):
        d = polytopic_tube_mpc(p.system, p.W, p.X, p.U, Z=Z, N=N, Q=p.Q, R=p.R, P=alg.P, terminal_set=alg.terminal_set)
        tube[f"N={N}"] = _latency(QPSolver(d.feasibility(), plugin="highs", fallback=None),
                                  xs[: 3 if fast else 10] * 0.25)
    out["tube15_lp"] = tube
    base = tube[f"N={1 if fast else 5}"]["median_s"]
    out["ratios_tube15_over"] = {**{f"ch3_{k}": base / v["median_s"] for k, v in ch3.items()},
                                 **{f"alg1_{k}": base / v["median_s"] for k, v in a1.items()},
                                 **{f"ch3_warm_{k}": base / v["median_s"] for k, v in ch3_w.items()},
                                 **{f"alg1_warm_{k}": base / v["median_s"] for k, v in a1_w.items()}}

    out["per_control_step_from_python"] = _per_step(p, bank, alg, work, fast)

    offline = {}
    for N in ((3,) if fast else (3, 5, 7)):
        row = {}
        for label, cutoff in (("vertex", None), ("binomial_cutoff_3", 3 if N > 3 else None)):
            if label != "vertex" and cutoff is None:
                continue
            t = time.perf_counter()
            tightening_bounds(p.system, p.X, alg.terminal_set, N=N, cutoff=cutoff)
            row[label + "_s"] = time.perf_counter() - t
        offline[f"N={N}"] = row
    out["bounds_offline_s"] = offline
    out["text_bounds_offline_s"] = {"N=2": 0.0279, "N=3": 0.0687}
    return out
