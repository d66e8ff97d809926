"""E14 — §6.6: Algorithm 4, robust adaptive MPC with a learned time-varying offset (Figs. 6.1, 6.2).

Text: Θ_t always contains the true offset (Prop. 6.1), and 100 Monte-Carlo trajectories satisfy
(6.23) robustly (Theorem 6.1). No numbers are given. Beside the text: the controller runs compiled
(warm DAQP) with the template parameter set, one declaration and 0 rebuilds; the text's growing
form (6.7) runs once for what it costs (a rebuild per step, facets growing as r_0 + 4t).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import set_membership_ampc as sm
from casadi_rmpc.codegen import compile_solver
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.solvers import QPSolver

from . import _ch6

SUMMARY = "§6.6: Algorithm 4 with a learned offset set; Θ_t ∋ θ^a and 100 robust trajectories (Figs. 6.1, 6.2)"
CLAIMS = (
    Claim("truth_always_inside", "Prop. 6.1: Θ_t always contains the true offset", "claims/truth_always_inside", kind="guarantee"),
    Claim("mc_no_violations", "Theorem 6.1: 100 Monte-Carlo trajectories satisfy (6.23) robustly", "claims/mc_no_violations", kind="guarantee"),
    Claim("recursively_feasible", "Theorem 6.1: recursive feasibility", "claims/recursively_feasible", kind="guarantee"),
    Claim("no_rebuilds_template", "the fixed-complexity template form never rebuilds its solver", "claims/no_rebuilds_template", kind="guarantee"),
)
SKEWED_E = [[1.0, 0.5], [0.0, 1.0]]  # a non-diagonal E, where the box template is an outer bound


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, K, XN, r_lqr, tried, d = sm.offset_setup()
    T = 10 if fast else _ch6.E14_T
    solver = compile_solver(d, out / "codegen")
    mc = _ch6.e14_monte_carlo(solver, prob, 4 if fast else 100, T, seed, prob.X, prob.U)

    r0, ctl0, log0, plant0 = sm.offset_run(solver, prob, seed, T)
    grow = sm.offset_growing_run(prob, K, XN, 4 if fast else _ch6.E14_GROWING_T, seed)
    identical = sm.set_areas(prob, r0.u, seed)
    skewed = sm.set_areas(prob, r0.u, seed, E=SKEWED_E)
    step_s = float(np.median(r0.latency_s))
    figs = [_ch6.fig_parameter_sets(log0.bounds, plant0.theta_history, out / "parameter_sets.png",
                                    "Fig. 6.1 (§6.6): Feasible Parameter Set evolution"),
            _ch6.fig_trajectories(mc["trajectories"], prob.X, out / "monte_carlo.png",
                                  f"Fig. 6.2 (§6.6): {mc['mc']['runs']} closed-loop trajectories"),
            _ch6.fig_growing_cost(grow, step_s, out / "growing_form_cost.png",
                                  "Growing (6.7) vs template parameter sets: time per step")]
    return {
        "problem": prob.source, "fast": fast, "N": prob.N, "T": T,
        "K": K.tolist(), "R_LQR": r_lqr, "terminal_set_6_16": {"R_LQR_tried": tried, "area": XN.volume(),
                                                              "rows": XN.n_constraints},
        "mc": mc["mc"],
        "theta_contains_truth": mc["theta_contains_truth"] and all(grow["truth_inside"]),
        "truth_checks": mc["truth_checks"] + len(grow["truth_inside"]),
        "rebuilds": {"template_compiled": ctl0.rebuilds, "growing_6_7": len(grow["rebuild_s"]),
                     "matrix_updates_compiled": solver.matrix_updates},
        "facets_per_step": {"growing_6_7": grow["facets"], "template": len(d.info["theta_normals"])},
        "online_time_s": {
            "template_compiled": {"set_update": mc["update_s"], "solve": mc["solve_s"],
                                  "step_median_s": step_s},
            "growing_6_7": {"set_update_median_s": float(np.median(grow["update_s"])) if grow["update_s"] else None,
                            "rebuild_s": grow["rebuild_s"], "solve_s": grow["solve_s"],
                            "statuses": grow["status"]},
        },
        "conservatism_template_vs_growing": {
            "E_identity": {"area_ratio_max": identical["template_over_growing_max"],
                           "truth_inside_both": identical["truth_inside_both"]},
            "E_skewed": {"E": SKEWED_E, "area_ratio_max": skewed["template_over_growing_max"],
                         "area_ratio_median": skewed["template_over_growing_median"],
                         "truth_inside_both": skewed["truth_inside_both"]},
        },
        "qp_size": d.size(),
        "theta_representation": d.info["theta_representation"],
        "choices": {**_ch6.CHOICES, "growing_form_steps": 4 if fast else _ch6.E14_GROWING_T,
                    "fast_mode": "4 runs of 10 steps; growing form 4 steps" if fast else None},
        "claims": {"truth_always_inside": mc["theta_contains_truth"],
                   "mc_no_violations": mc["mc"]["state_violations"] == 0 and mc["mc"]["input_violations"] == 0,
                   "recursively_feasible": mc["mc"]["infeasible_steps"] == 0,
                   "no_rebuilds_template": ctl0.rebuilds == 0},
        "figures": figs,
    }


def codegen_declarations() -> dict:
    return {"offset_adaptive_N6": sm.offset_setup()[5]}


def export_controllers() -> dict:
    """`casadi-rmpc export`: (6.15) with its learner (6.6)-(6.7) on the target, replaying E14's
    closed loop (seed 0): every step learns in C from the last transition and solves in C."""
    prob, _, _, _, _, d = sm.offset_setup()
    res, _, _, _ = sm.offset_run(QPSolver(d), prob, 0, _ch6.E14_T)
    return {"offset_adaptive_N6": {"what": d, "learner": sm.offset_learner(prob), "trace": (res.x, res.u)}}
