"""Shared machinery of E04, E06, E07, E09, E10, E11 (P-2.54): the LPV controllers, their ROAs,
online/offline times and Monte-Carlo runs.

Choices the text leaves open (recorded in every results.json through ``CHOICES``):
* the direction set 𝒱 of Algorithm 2: n_v directions evenly spaced on the unit circle;
* the Ch. 3 ROA (Definition 3.1, a union over N_t): the union of the Algorithm-2 inner
  approximations of each N_t-step set; areas of unions and intersections are measured on a fine
  grid (400 x 400 points over X), areas of single convex sets exactly;
* the tube MPC of [15]: `polytopic_tube_mpc` (vertex-control homothetic tube), feasibility by
  its LP (zero objective) with HiGHS; its QP with 10^4 rows per stage is out of reach of the QP
  solvers we ship, so its online time is the LP's (a lower bound on its QP's);
* norm p = ∞ everywhere; P_N from (3.15) with equality.
"""

from __future__ import annotations

import time

import numpy as np

from casadi_rmpc import plotting
from casadi_rmpc.experiments.montecarlo import ClosedLoopTally
from casadi_rmpc.experiments.seeds import seed_sequence
from casadi_rmpc.formulations import algorithm1, polytopic_tube_mpc, simple_robust_mpc
from casadi_rmpc.formulations.problems import K_CH3, K_CH4, KZ_E06, KZ_E09, p2_25, p2_54  # noqa: F401 - re-exported for the scenarios
from casadi_rmpc.plants import LinearPlant
from casadi_rmpc.runtime import MPCController, ShrinkingHorizonController, simulate
from casadi_rmpc.sets import Polytope, convex_hull, grid_points, minimal_rpi_lpv, share_inside, union_area  # noqa: F401
from casadi_rmpc.solvers import QPSolver, SolverBank, direction_hull  # noqa: F401 - the scenarios call _lpv.direction_hull
from casadi_rmpc.solvers.roa import certified_roa
from casadi_rmpc.timing import stats, time_calls

from ._lti import progress_bar

CHOICES = {
    "directions": "n_v unit vectors evenly spaced on the circle (𝒱 unspecified)",
    "ch3_roa": "union over N_t of Algorithm-2 inner approximations (Def. 3.1); union areas on a 400x400 grid",
    "tube15": "vertex-control homothetic tube after [15, §5], X_0 = {x_t}, feasibility LP with HiGHS",
    "tube15_online_time": "LP feasibility solve (its QP is too large for the QP solvers shipped)",
    "norm": "inf", "P_N": "(3.15) with equality", "Z": "LPV mRPI outer approximation, scale <= 1.01",
}


def summary(values) -> dict:
    """Median and p90 of timing samples (seconds), and their count."""
    st = stats(values)
    return {"median_s": st["median_s"], "p90_s": st["p90_s"], "samples": st["samples"]}


def n_directions(fast: bool) -> int:
    return 16 if fast else 64


# --------------------------------------------------------------------------- controllers
def ch3(N: int, K=K_CH3, terminal_set=None):
    prob = p2_54()
    t = time.perf_counter()
    bank = simple_robust_mpc(prob.system, K, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, terminal_set=terminal_set)
    offline = time.perf_counter() - t
    return prob, bank, [QPSolver(d) for d in bank.declarations], offline


def alg1(N: int = 3, uncertainty: str = "time_invariant", terminal_set=None):
    prob = p2_54()
    t = time.perf_counter()
    a = algorithm1(prob.system, K_CH4, prob.W, prob.X, prob.U, N=N, Q=prob.Q, R=prob.R, uncertainty=uncertainty, terminal_set=terminal_set)
    offline = time.perf_counter() - t
    return prob, a, [QPSolver(d) for d in a.declarations], offline


# --------------------------------------------------------------------------- ROAs
def lpv_z(K) -> tuple[Polytope, dict]:
    prob = p2_54()
    t = time.perf_counter()
    res = minimal_rpi_lpv(prob.system, K, prob.W, epsilon=1e-2)
    return res.set, {"time_s": time.perf_counter() - t, "vertices": len(res.set.vertices), "scale": res.info["scale"],
                     "verified_invariant": res.is_invariant, "area": res.set.volume(), "K": np.asarray(K).tolist()}


def tube15_roa(Z, terminal_set, P, horizons, grid_n: int):
    """Grid ROA of the tube MPC for each horizon (feasibility LP), hull and LP times."""
    prob = p2_54()
    pts = grid_points(prob.X, grid_n)
    out = {}
    for N in horizons:
        d = polytopic_tube_mpc(prob.system, prob.W, prob.X, prob.U, Z=Z, N=N, Q=prob.Q, R=prob.R, P=P, terminal_set=terminal_set)
        s = QPSolver(d.feasibility(), plugin="highs", fallback=None)
        feas, times = [], []
        bar = progress_bar(f"tube [15] N={N}")
        for x in (bar(pts) if bar else pts):
            sol = s.solve(x)
            feas.append(sol.success)
            times.append(sol.solve_time_s)
        feas = np.array(feas)
        hull = convex_hull(pts[feas]) if feas.sum() > 2 else None
        times = np.array(times)
        out[N] = {"hull": hull, "feasible_points": int(feas.sum()), "size": d.size(), "declaration": d,
                  "times": times[feas], "times_all": times,  # infeasible LPs stop early: report both
                  "area": 0.0 if hull is None else hull.volume()}
    return out


def tube15_certified(entry: dict, n_dirs: int) -> dict:
    """The tube MPC's ROA for one horizon between certified polytopes (``certified_roa`` on its
    feasibility LP), with its grid hull (the text's measure) checked inside the outer one."""
    return certified_roa(entry["declaration"].feasibility(), n_dirs, p2_54().X, grid_hull=entry["hull"])


# --------------------------------------------------------------------------- timing and Monte Carlo
def online_times(solvers, xs) -> dict:
    """Per-N_t solve() wall time (median, p90) at the given states."""
    out = {}
    for Nt, s in enumerate(solvers, start=1):
        st = time_calls(s.solve, xs)
        out[f"N_t={Nt}"] = {"median_s": st["median_s"], "p90_s": st["p90_s"], "samples": st["samples"]}
    return out


def warm_online_times(declarations, xs, out) -> dict:
    """online_times with the warm-started DAQP backend (compiled into ``out/codegen``)."""
    from casadi_rmpc.codegen import compile_solver

    return online_times([compile_solver(d, out / "codegen") for d in declarations], xs)


def starts_from(polys, n_max: int, scale: float = 0.999) -> np.ndarray:
    V = np.vstack([P.vertices for P in polys if P is not None]) * scale
    if len(V) > n_max:
        V = V[np.linspace(0, len(V) - 1, n_max).astype(int)]
    return V


def monte_carlo(make_controller, starts, steps: int, seed: int, X, U) -> dict:
    """Closed loop from ``starts`` with the LPV model switched among the 16 vertex realizations
    every step, and held at the true (A, B) of (2.54); vertex disturbances."""
    prob = p2_54()
    true = p2_25().system  # the true (A, B) of (2.54) is the P-2.25 system
    true_model = [(true.A, true.B)]
    out = {"steps_per_run": steps, "seed": seed, "starts": len(starts), "disturbance": "vertex of W"}
    for label, models, switching in (("vertex_switching", prob.system.vertex_pairs, True),
                                     ("true_model", true_model, False)):
        tally = ClosedLoopTally()
        for i, x0 in enumerate(starts):
            plant = LinearPlant(prob.system.nominal, prob.W, "vertex", seed=seed_sequence(seed, "start", i), models=models,
                                model_switching=switching)
            tally.add(simulate(make_controller(), plant, x0, steps), X, U, steps)
        out[label] = tally.to_dict()
    return out


def ch3_controller(solvers):
    """Ch. 3's closed loop: every horizon solved, the cheapest feasible applied (3.9)-(3.10)."""
    bank = SolverBank(solvers)
    return lambda: MPCController(bank)


def alg1_controller(solvers):
    prob = p2_54()
    return lambda: ShrinkingHorizonController(solvers, prob.system, prob.W)


# --------------------------------------------------------------------------- figures
def roa_figure(entries, path, title: str, ellipse=None, ellipse_label=None):
    """entries: list of (label, [polygons]) drawn as filled regions."""
    prob = p2_54()
    fig, ax = plotting.new_axes(title)
    prob.X.plot(ax, fill=False, color="grey", ls=":", label="X")
    for label, polys in entries:
        color = None  # one colour per entry: the first polygon's, reused by the others
        for i, P in enumerate(p for p in polys if p is not None):
            P.plot(ax, alpha=0.15, label=label if i == 0 else None, color=color)
            color = ax.lines[-1].get_color()
    if ellipse is not None:
        B = ellipse.boundary()
        ax.plot(B[:, 0], B[:, 1], "k--", label=ellipse_label)
    ax.legend(fontsize=8, loc="upper right")
    return plotting.save(fig, path)


def time_table_figure(columns: dict, path, title: str):
    """Median online time per horizon and method (bars, log scale) — Tables 3.1/4.1 as a figure."""
    fig, ax = plotting.new_axes(title, xlabel="horizon", ylabel="median online time [s]")
    names = list(columns)
    horizons = sorted({h for c in columns.values() for h in c})
    width = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        vals = [columns[name].get(h, np.nan) for h in horizons]
        ax.bar(np.arange(len(horizons)) + i * width, vals, width, label=name)
    ax.set_xticks(np.arange(len(horizons)) + width * (len(names) - 1) / 2)
    ax.set_xticklabels(horizons)
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    return plotting.save(fig, path)


def no_violations(mc: dict) -> bool:
    return all(mc[k]["state_violations"] == 0 and mc[k]["input_violations"] == 0
               for k in ("vertex_switching", "true_model"))


# --------------------------------------------------------------------------- [19] and [71]
def tube19_ellipsoid(fast: bool):
    """The ROA of [19] on this example (Remark 2.7): its LMI ellipsoidal terminal set, with the
    α log-search (40 values in full mode, 12 in fast mode)."""
    from casadi_rmpc.solvers.lmi import ellipsoidal_rpi_set

    prob = p2_54()
    alphas = 1.0 - np.logspace(-3, 0, 12 if fast else 40, endpoint=False)
    ell, rec = ellipsoidal_rpi_set(prob.system, prob.W, prob.X, prob.U, alphas=alphas)
    rec = {k: v for k, v in rec.items() if k != "search"}
    return ell, {**rec, "area": ell.area, "K": ell.K.tolist()}
