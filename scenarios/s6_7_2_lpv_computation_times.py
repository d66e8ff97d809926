"""E16 — §6.7.2: online computation times of the adaptive Ch. 3 robust MPC per horizon (Table 6.1).

Text (Gurobi, i9): 3.3 / 2.6 / 3.8 ms for N_t = 1, 2, 3. Measured here along the E15 primary run,
per horizon, interpreted (CasADi qpsol) and compiled (warm DAQP, one library per horizon, the
learned vertex models and w̃_max updated in place), and the set update separately.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.algorithms import set_membership_ampc as sm
from casadi_rmpc.codegen import compile_bank
from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.solvers import QPSolver
from casadi_rmpc.timing import stats

from . import _ch6, _lpv

SUMMARY = "§6.7.2: online times of the adaptive Ch. 3 RMPC per N_t, interpreted and compiled (Table 6.1)"
CLAIMS = (
    Claim("faster_than_table_6_1", "Table 6.1: 3.3 / 2.6 / 3.8 ms per N_t = 1, 2, 3 (ours at most that, every horizon)", "claims/faster_than_table_6_1_every_horizon"),
    Claim("no_violations", "closed loop: no violation", "claims/no_violations", kind="guarantee"),
)
TEXT_TABLE_6_1_S = {"N_t=1": 0.0033, "N_t=2": 0.0026, "N_t=3": 0.0038}


def _times(r):
    per = {f"N_t={h}": stats([s.solution.members[h - 1].solve_time_s for s in r.steps]) for h in (1, 2, 3)}
    step = stats(r.latency_s)
    detail = {k: stats([s.detail[k] for s in r.steps]) for k in ("update_s", "parameters_s", "solve_s")}
    return per, step, detail


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, system, bank = sm.lpv_setup()
    T = 15 if fast else 200
    x0 = np.array([-0.9, 0.9])
    results, runs = {}, {}
    for label, solvers in (("interpreted", [QPSolver(d) for d in bank.declarations]),
                           ("compiled", list(compile_bank(bank.bank, out / "codegen")))):
        r, ctl, par, learner = sm.lpv_run(solvers, prob, system, "vertex", seed, T, x0)
        per, step, detail = _times(r)
        v = r.violations(prob.X, prob.U)
        results[label] = {"per_horizon_solve": per, "step": step, "split": detail,
                          "all_horizons_median_s": sum(p["median_s"] for p in per.values()),
                          "violations": v, "infeasible_steps": len(r.steps) - r.feasible_steps,
                          "rebuilds": ctl.rebuilds,
                          "matrix_updates": sum(getattr(s, "matrix_updates", 0) for s in solvers[:1])}
        runs[label] = r
    comp = results["compiled"]
    text_total = sum(TEXT_TABLE_6_1_S.values())
    return {
        "problem": prob.source, "fast": fast, "T": T, "x0": x0.tolist(),
        "online_time_s": results,
        "text_table_6_1_s": TEXT_TABLE_6_1_S,
        "speedup_vs_table_6_1": {"per_horizon_compiled": {k: TEXT_TABLE_6_1_S[k] / comp["per_horizon_solve"][k]["median_s"]
                                                          for k in TEXT_TABLE_6_1_S},
                                 "whole_step_compiled": text_total / comp["step"]["median_s"]},
        "same_inputs_interpreted_compiled": bool(np.allclose(runs["interpreted"].u, runs["compiled"].u, atol=1e-6)),
        "choices": {**_ch6.CHOICES, "E16_run": f"{T} steps of the E15 primary run (w at W's vertices), x0 = (-0.9, 0.9)",
                    "E16_timing": "median over the run's steps; the 'step' time is learning + parameters + all three solves"},
        "claims": {"no_violations": all(r["violations"]["state"] == 0 and r["violations"]["input"] == 0 for r in results.values()),
                   "faster_than_table_6_1_every_horizon": all(comp["per_horizon_solve"][k]["median_s"] < TEXT_TABLE_6_1_S[k]
                                                              for k in TEXT_TABLE_6_1_S)},
        "figures": [_lpv.time_table_figure(
            {label: {h: results[label]["per_horizon_solve"][f"N_t={h}"]["median_s"] for h in (1, 2, 3)} for label in results}
            | {"text: Table 6.1 (Gurobi)": {h: TEXT_TABLE_6_1_S[f"N_t={h}"] for h in (1, 2, 3)}},
            out / "online_times.png", "Table 6.1 (§6.7.2): online solve time per horizon")],
    }


