"""E15 — §6.7.1: set-membership adaptation of an LPV model's parameter set under Ch. 3's robust
MPC; Θ_t shrinks and the approximate ROA grows (Figs. 6.3, 6.4). No numbers in the text.

The text cites [12, §3.1] for the update without equations: the update used is the standard one
(see ``learning.LPVParameterSet``). The controller uses the fixed-complexity form (a box in R^3,
8 vertex models, one declared bank); the text's growing form runs on the same data beside it, for
what the box costs. The disturbance law is unspecified: the primary run draws w from W's vertices
(every measurement then cuts Θ_t through the truth and the box converges to it), the uniform run
is reported beside it (there the recursive box keeps much more volume than the exact set).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import set_membership_ampc as sm
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.solvers import QPSolver

from . import _ch6

SUMMARY = "§6.7.1: LPV set-membership adaptation + Ch. 3 RMPC: Θ_t shrinks, the approx. ROA grows (Figs. 6.3, 6.4)"
CLAIMS = (
    Claim("theta_shrinks", "Fig. 6.3: Θ_t shrinks", "claims/theta_shrinks"),
    Claim("roa_grows", "Fig. 6.4: the approximate ROA grows", "claims/roa_grows"),
    Claim("no_violations", "closed loop: no violation", "claims/no_violations", kind="guarantee"),
)
SAMPLERS = ("vertex", "uniform")


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, system, bank = sm.lpv_setup()
    solvers = [QPSolver(d) for d in bank.declarations]
    n_dirs = 16 if fast else 64
    T = 15 if fast else _ch6.E15_T
    par0 = sm.LPVParameters(prob)(sm.lpv_learner(prob))
    area0, per0, polys0 = sm.lpv_roa(bank, par0, n_dirs, prob.X)
    big = max((p for p in polys0 if p is not None), key=lambda p: p.volume())
    x0 = 0.95 * big.vertices[np.argmin(big.vertices @ np.array([1.0, -1.0]))]  # a far corner of the initial ROA
    variants, final_polys = {}, None
    for sampler in SAMPLERS:
        r, ctl, par, learner = sm.lpv_run(solvers, prob, system, sampler, seed, T, x0)
        area1, per1, polys1 = sm.lpv_roa(bank, par(learner), n_dirs, prob.X)
        vols = sm.lpv_set_volumes(prob, r.x, r.u)
        v = r.violations(prob.X, prob.U)
        variants[sampler] = {
            "steps": len(r.steps), "state_violations": v["state"], "input_violations": v["input"],
            "infeasible_steps": len(r.steps) - r.feasible_steps,
            "theta_contains_truth": bool(all(par.inside)),
            "theta_volume": vols["template"], "theta_volume_growing": vols["growing"],
            "growing_facets": vols["growing_facets"],
            "w_tilde_final": {"template": vols["w_tilde_final_template"], "growing": vols["w_tilde_final_growing"]},
            "theta_volume_shrinks_monotonically": bool(np.all(np.diff(vols["template"]) <= 1e-9)),
            "w_tilde_max": [par.w_tilde[0], par.w_tilde[-1]],
            "roa_area_initial": area0, "roa_area_final": area1,
            "roa_area_per_Nt_initial": per0, "roa_area_per_Nt_final": per1,
            "horizons_used": {str(h): sum(s.horizon == h for s in r.steps) for h in (1, 2, 3)},
            "rebuilds": ctl.rebuilds,
        }
        if sampler == SAMPLERS[0]:
            final_polys, primary_par = polys1, par
    prim = variants[SAMPLERS[0]]
    figs = [_ch6.fig_parameter_sets(primary_par.bounds, np.tile(prob.theta_true, (len(primary_par.bounds), 1)),
                                    out / "parameter_sets.png", "Fig. 6.3 (§6.7.1): Feasible Parameter Sets over time"),
            _ch6.fig_roa_growth(polys0, final_polys, prob.X, out / "roa.png",
                                f"Fig. 6.4 (§6.7.1): approx. ROA at t = 0 and t = {T}")]
    return {
        "problem": prob.source, "fast": fast, "T": T, "x0": x0.tolist(),
        "theta_contains_truth": all(v["theta_contains_truth"] for v in variants.values()),
        "roa_area_initial": prim["roa_area_initial"], "roa_area_final": prim["roa_area_final"],
        "variants": variants,
        "mc": {"runs": len(variants), "steps": sum(v["steps"] for v in variants.values()),
               "state_violations": sum(v["state_violations"] for v in variants.values()),
               "input_violations": sum(v["input_violations"] for v in variants.values()),
               "infeasible_steps": sum(v["infeasible_steps"] for v in variants.values())},
        "rebuilds": sum(v["rebuilds"] for v in variants.values()),
        "choices": {**_ch6.CHOICES, "E15_length": f"{T} steps", "E15_x0": "0.95 x the initial ROA's corner along (-1, 1)",
                    "E15_disturbance": "primary: w at W's vertices (uniform choice); also w uniform in W",
                    "E15_parameter_set": "template form (box in R^3, 8 vertex models)",
                    "E15_roa": f"union over N_t of Algorithm-2 hulls, {n_dirs} directions; areas on a grid"},
        "claims": {"roa_grows": prim["roa_area_final"] > prim["roa_area_initial"],
                   "theta_shrinks": prim["theta_volume"][-1] < prim["theta_volume"][0],
                   "no_violations": all(v["state_violations"] == 0 and v["input_violations"] == 0 for v in variants.values())},
        "figures": figs,
    }


def codegen_declarations() -> dict:
    _, _, bank = sm.lpv_setup()
    return {f"adaptive_ch3_N{i + 1}": d for i, d in enumerate(bank.declarations)}


def export_controllers() -> dict:
    """`casadi-rmpc export`: the adaptive bank, its learned vertex models and w̃ offsets as inputs."""
    _, _, bank = sm.lpv_setup()
    return {"adaptive_ch3_bank": bank.bank}
