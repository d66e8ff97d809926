"""Flagship (`make demo`): the Chapter 3 robust MPC of P-2.54, compiled to C, controlling a MuJoCo
block on a rail.

1. Declare (3.8) for N_t = 1..5 once (P-2.54, K = -[0.4866, 0.4374], ∞-norm net-additive bound).
2. Generate, build and load a C solver per horizon; check them against the interpreted ones.
3. Identify (A, B) of the MuJoCo model over one control period by least squares, and check that the
   identified pair lies in the LPV uncertainty set (Ā + P_A, B̄ + P_B) of P-2.54; the disturbance
   force bound is chosen so that its effect per control period lies in W = {|w|∞ <= 0.1}, and the
   residual of the identified model under that force is measured.
4. Run the adaptive-horizon controller (3.9)-(3.10) on compiled solvers against MuJoCo from the
   vertices of the approximate ROA, and count constraint violations, fallbacks and deadline misses.
5. Write the ROA figure, the trajectories with the constraints, and a latency table
   (interpreted vs compiled from Python vs the stand-alone C harness).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

from casadi_rmpc import plotting
from casadi_rmpc.codegen import compile_bank, compile_casadi_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.codegen_check import codegen_report
from casadi_rmpc.experiments.seeds import seed_sequence, stream
from casadi_rmpc.formulations import simple_robust_mpc
from casadi_rmpc.formulations.problems import K_CH3 as K
from casadi_rmpc.formulations.problems import p2_54
from casadi_rmpc.runtime import MPCController, ShiftedPlanFallback, run_loop
from casadi_rmpc.sets import grid_roa
from casadi_rmpc.solvers import SolverBank
from casadi_rmpc.timing import time_calls

from ._lti import progress_bar, stage

SUMMARY = "Flagship: Ch. 3 robust MPC (P-2.54) compiled to C, run against a MuJoCo block on a rail"
CLAIMS = (
    Claim("no_state_violations", "Ch. 3 robust MPC on MuJoCo: no state constraint violated", "mujoco_loop/state_violations", "equals", 0, kind="guarantee"),
    Claim("no_input_violations", "Ch. 3 robust MPC on MuJoCo: no input constraint violated", "mujoco_loop/input_violations", "equals", 0, kind="guarantee"),
    Claim("no_fallbacks", "the compiled solvers never needed the fallback", "mujoco_loop/fallbacks", "equals", 0, kind="guarantee"),
    Claim("w_within_W", "the identified model's residuals lie in W (the plant fits P-2.54)", "identification/w_within_W", kind="guarantee"),
    Claim("delta_A_in_P_A", "the identified A - Ā lies in P-2.54's P_A", "identification/delta_A_in_P_A", kind="guarantee"),
    Claim("delta_B_in_P_B", "the identified B - B̄ lies in P-2.54's P_B", "identification/delta_B_in_P_B", kind="guarantee"),
    Claim("compiled_as_interpreted", "every compiled horizon gives the interpreted solver's status on every checked state",
          "codegen_checks/status_mismatches", "equals", 0, kind="guarantee"),
    Claim("warm_as_interpreted", "the warm-started C backend gives the interpreted solver's status on every checked state",
          "codegen_checks/warm_status_mismatches", "equals", 0, kind="guarantee"),
    Claim("warm_harness_self_checks", "the stand-alone C harness of every horizon reproduces Python's answers",
          "codegen_checks/warm_harness_self_checks_passed", kind="guarantee"),
)
USES_MUJOCO = True
ASSET = "block_rail.xml"  # an MJCF asset of casadi_rmpc.plants
N = 5
CONTROL_DT = 0.05  # the sampling time implied by A = [[1, 0.05], [0, 1]]
B_GAIN = 1.1  # B = [0, 1.1]^T: u changes the velocity by 1.1 u per control period
MASS = 1.0


def in_vertex_hull(M, vertices) -> bool:
    """Is matrix M a convex combination of the vertex matrices? (LP feasibility)"""
    V = np.array([v.ravel() for v in vertices]).T
    n = V.shape[1]
    res = linprog(np.zeros(n), A_eq=np.vstack([V, np.ones((1, n))]), b_eq=np.append(M.ravel(), 1.0),
                  bounds=[(0, None)] * n, method="highs")
    return res.status == 0


def make_plant(seed, force_bound: float):
    from casadi_rmpc.plants.mujoco_plant import MujocoPlant, asset_path

    hold = int(round(CONTROL_DT / 0.01))
    return MujocoPlant(asset_path(ASSET), ["slide"], [[MASS * B_GAIN / CONTROL_DT]],
                       disturbance=("block", [force_bound, 0.0, 0.0]), hold=hold, seed=seed)


def identify(plant, rng, samples: int = 200):
    """Least squares on one-control-period transitions without disturbance: x+ = A x + B u."""
    plant.disturbance_enabled = False
    substeps = int(round(CONTROL_DT / plant.dt))
    X, Y = [], []
    for _ in range(samples):
        x, u = rng.uniform(-8, 8, 2), rng.uniform(-4, 4, 1)
        plant.reset(x)
        for _ in range(substeps):
            xn = plant.step(u)
        X.append(np.concatenate([x, u]))
        Y.append(xn)
    plant.disturbance_enabled = True
    theta, *_ = np.linalg.lstsq(np.array(X), np.array(Y), rcond=None)
    return theta.T[:, :2], theta.T[:, 2:], float(np.abs(np.array(X) @ theta - np.array(Y)).max())


def disturbance_residual(plant, A, B, rng, samples: int = 300) -> float:
    """max |x+ - (A x + B u)|∞ with the random disturbance force on."""
    substeps = int(round(CONTROL_DT / plant.dt))
    worst = 0.0
    for _ in range(samples):
        x, u = rng.uniform(-8, 8, 2), rng.uniform(-4, 4, 1)
        plant.reset(x)
        for _ in range(substeps):
            xn = plant.step(u)
        worst = max(worst, float(np.max(np.abs(xn - A @ x - B @ u))))
    return worst


def run(fast: bool, seed: int, out: Path) -> dict:
    prob = p2_54()
    rng = stream(seed)
    stage("flagship", 1, 6, "declaring (3.8) for N_t = 1..5 and the terminal set (3.5)")
    t0 = time.perf_counter()
    bank = simple_robust_mpc(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R)
    offline_s = time.perf_counter() - t0

    # 2. C solvers, one per horizon (CasADi-generated and warm-started DAQP), and the interpreted ones
    stage("flagship", 2, 6, "generating and building C solvers for N_t = 1..5 (two backends, gcc)")
    cg_dir = out / "codegen"
    t0 = time.perf_counter()
    compiled = SolverBank([compile_casadi_solver(d, cg_dir) for d in bank.declarations])
    warm = compile_bank(bank.bank, cg_dir)  # the real-time backend, one library per horizon
    build_s = time.perf_counter() - t0
    interpreted = SolverBank.interpreted(bank.declarations)

    # ROA of the adaptive-horizon controller (Def. 3.1: union over N_t), 10x10 grid as §3.4.1
    stage("flagship", 3, 6, "gridding the region of attraction with the compiled bank")
    n = 10 if fast else 25
    roa = grid_roa(lambda x: compiled.solve(x).success, prob.X, n, progress=progress_bar("ROA grid"))

    # 3. identification and the disturbance bound
    stage("flagship", 4, 6, "identifying (A, B) of the MuJoCo block and checking it lies in the LPV set")
    force_bound = 0.95 * 0.1 * MASS / CONTROL_DT  # Δv = F dt / m <= 0.095 < 0.1
    plant = make_plant(seed, force_bound)
    A_id, B_id, fit_resid = identify(plant, rng)
    dA, dB = A_id - prob.system.nominal.A, B_id - prob.system.nominal.B
    in_set = {"delta_A_in_P_A": in_vertex_hull(dA, prob.system.delta_A),
              "delta_B_in_P_B": in_vertex_hull(dB, prob.system.delta_B)}
    w_resid = disturbance_residual(plant, A_id, B_id, rng, 100 if fast else 400)

    # 4. closed loop on MuJoCo from the ROA vertices
    stage("flagship", 5, 6, "closed loop on MuJoCo from the ROA vertices (warm-started DAQP bank)")
    steps = 40 if fast else 200
    starts = roa.hull.vertices if not fast else roa.hull.vertices[:3]
    viol_x = viol_u = faults = misses = 0
    fault_kinds = []
    lat, trajs, inputs = [], [], []
    for i, x0 in enumerate(starts):
        stage("flagship", 5, 6, f"  start {i + 1} of {len(starts)}: {steps} steps at 20 Hz")
        ctrl = MPCController(warm, fallback=ShiftedPlanFallback(K, prob.U, shift="open_loop"))
        res = run_loop(ctrl, make_plant(seed_sequence(seed, "start", i), force_bound), steps, CONTROL_DT, x0=x0)
        viol_x += int(np.sum(~prob.X.contains(res.x, tol=1e-9)))
        viol_u += int(np.sum(~prob.U.contains(res.u, tol=1e-9)))
        faults += len(res.faults)
        fault_kinds.extend(f"{f.kind}: {f.action}" for f in res.faults)
        misses += res.deadline_misses
        lat.extend(res.latency_s.tolist())
        trajs.append(res.x)
        inputs.append(res.u)

    # 5. latency: all five horizons per step, interpreted vs compiled (Python) vs C harness
    stage("flagship", 6, 6, "latency: interpreted vs compiled vs the stand-alone C harness, per horizon")
    xs = roa.points[roa.feasible][: 20 if fast else 200]
    table = {}
    for Nt, d in enumerate(bank.declarations, start=1):
        stage("flagship", 6, 6, f"  N_t = {Nt} of {N}: {100 if fast else 1000} states against the interpreted "
                                "solver, both C harnesses")
        entry = codegen_report(f"N_t={Nt}", d, cg_dir, samples=100 if fast else 1000, lim=9.0, seed=seed,
                               harness_cases=30 if fast else 200, repeats=3 if fast else 5)
        table[f"N_t={Nt}"] = {k: entry[k] for k in ("harness_median_us", "harness_p99_us", "python_compiled_median_us",
                                                      "python_interpreted_median_us", "status_mismatches",
                                                      "resolved_interpreted_failures",
                                                      "equivalence_max_abs_diff", "hash", "warm_harness_median_us",
                                                      "warm_harness_p99_us", "warm_python_median_us",
                                                      "warm_harness_sequence_median_us",
                                                      "warm_status_mismatches", "warm_resolved_interpreted_failures",
                                                      "warm_equivalence_max_abs_diff",
                                                      "warm_harness_self_check_passed")}
    total = {k: sum(v[k] for v in table.values())
             for k in ("harness_median_us", "python_compiled_median_us", "python_interpreted_median_us",
                       "warm_harness_median_us", "warm_python_median_us", "warm_harness_sequence_median_us")}
    per_step = _per_step_us(compiled, xs), _per_step_us(interpreted, xs), _per_step_us(warm, xs)

    figs = [_roa_figure(prob, roa, bank, n, out / "roa.png"), _trajectory_figure(prob, trajs, inputs, out / "trajectories.png"),
            _latency_figure(table, out / "latency.png")]
    return {
        "problem": prob.source, "N": N, "K": K.tolist(), "w_tilde_max": bank.w_tilde_max,
        "offline_time_s": {"terminal_set_and_declarations": offline_s, "codegen_build": build_s},
        "roa": {"grid": n, "feasible_points": roa.n_feasible, "area": roa.area(),
                "terminal_set_area": bank.terminal_set.volume()},
        "identification": {"A": A_id.tolist(), "B": B_id.tolist(), "fit_max_residual": fit_resid, **in_set,
                           "disturbance_force_bound_N": force_bound,
                           "max_abs_w_under_disturbance": w_resid, "w_bound": 0.1,
                           "w_within_W": w_resid <= 0.1},
        "mujoco_loop": {"runs": len(starts), "steps_per_run": steps, "state_violations": viol_x,
                        "input_violations": viol_u, "fallbacks": faults, "fallback_kinds": sorted(set(fault_kinds)),
                        "deadline_misses": misses,
                        "control_dt_s": CONTROL_DT, "plant_dt_s": 0.01,
                        "latency_median_us": float(np.median(lat) * 1e6), "latency_p99_us": float(np.percentile(lat, 99) * 1e6)},
        "latency_us_per_horizon": table, "latency_us_all_horizons": total,
        "codegen_checks": {"status_mismatches": sum(v["status_mismatches"] for v in table.values()),
                           "warm_status_mismatches": sum(v["warm_status_mismatches"] for v in table.values()),
                           "warm_harness_self_checks_passed": all(v["warm_harness_self_check_passed"]
                                                                  for v in table.values())},
        "per_step_us": {"compiled_bank": per_step[0], "interpreted_bank": per_step[1], "warm_daqp_bank": per_step[2]},
        "loop_backend": {
            "ran": "warm-started DAQP (codegen.compile_solver), the fastest per step: "
                   f"{per_step[2]:.0f} us for the five horizons vs {per_step[1]:.0f} us interpreted and "
                   f"{per_step[0]:.0f} us CasADi-generated",
            "why_others_are_slower": "CasADi's generated qpsol (and the interpreted daqp) set DAQP up again at every "
                                     "call: dense copies of H and A, the Cholesky factor, M = A R^-1, a cold working "
                                     "set; the warm backend does that once and starts from the previous working set. "
                                     "The generated code is not faster than the interpreted call because that setup, "
                                     "not Python, dominates on these QPs"},
        "text_table_3_1_s": {"N_t=1": 0.0026, "N_t=2": 0.0023, "N_t=3": 0.0038, "N_t=4": 0.0056, "N_t=5": 0.0078},
        "choices": {"norm": "inf", "P_N": "(3.15) with equality", **bank.info,
                    "fallback": "shifted previous plan, then Kx clipped to U (ShiftedPlanFallback)",
                    "loop_solvers": "warm-started DAQP (casadi_rmpc.codegen.warm), one library per horizon"},
        "figures": figs,
    }


def _per_step_us(bank, xs) -> float:
    return time_calls(bank.solve, xs)["median_s"] * 1e6


def _roa_figure(prob, roa, bank, n, path):
    fig, ax = plotting.new_axes("Ch. 3 robust MPC on P-2.54: approximate ROA (union over N_t)")
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    roa.hull.plot(ax, alpha=0.25, label=f"ROA, inner approx.: hull of the feasible points of a {n}x{n} grid")
    bank.terminal_set.plot(ax, alpha=0.25, label="terminal set $X_N$ (3.5)")
    ax.plot(*roa.points[roa.feasible].T, "k.", ms=2, label="feasible grid points")
    ax.set_xlabel("position $x_1$ [m]")
    ax.set_ylabel("velocity $x_2$ [m/s]")
    ax.legend(fontsize=7, title="$X_N$ lies in the ROA; the grid hull may not cover all of it", title_fontsize=7,
              loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)
    return plotting.save(fig, path)


def _trajectory_figure(prob, trajs, inputs, path):
    import matplotlib.pyplot as plt

    plotting.new_axes()  # selects the Agg backend
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    prob.X.plot(axes[0], fill=False, color="grey", ls=":", label="X")
    for x, u in zip(trajs, inputs):
        line = axes[0].plot(x[:, 0], x[:, 1], lw=1)[0]
        axes[1].plot(np.arange(len(x)) * CONTROL_DT, x[:, 1], lw=1, color=line.get_color())
        axes[2].step(np.arange(len(u)) * CONTROL_DT, u[:, 0], where="post", lw=1, color=line.get_color())
    axes[0].set_title("MuJoCo closed loop from the ROA vertices")
    axes[0].set_xlabel("position $x_1$ [m]")
    axes[0].set_ylabel("velocity $x_2$ [m/s]")
    for ax, bound, what in ((axes[1], 8, "velocity $x_2$ [m/s]"), (axes[2], 4, "input $u$ (B u is the velocity change per step)")):
        ax.axhline(bound, color="r", ls="--")
        ax.axhline(-bound, color="r", ls="--", label="constraint")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(what)
        ax.legend(fontsize=7)
    return plotting.save(fig, path)


def _latency_figure(table, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    names = list(table)
    x = np.arange(len(names))
    bars = (("python_interpreted_median_us", "interpreted (Python)"), ("python_compiled_median_us", "compiled (Python)"),
            ("harness_median_us", "C harness"), ("warm_python_median_us", "warm DAQP (Python)"),
            ("warm_harness_median_us", "warm DAQP (C harness)"))
    for i, (key, label) in enumerate(bars):
        ax.bar(x + (i - 2) * 0.17, [table[n][key] for n in names], width=0.17, label=label)
    ax.set_xticks(x, names)
    ax.set_yscale("log")
    ax.set_ylabel("median latency per solve [µs]")
    ax.set_title("Online latency per horizon (Table 3.1 reports 2.3-7.8 ms)")
    ax.legend()
    return plotting.save(fig, path)
