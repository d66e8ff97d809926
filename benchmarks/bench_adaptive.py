"""Set-membership adaptive MPC (Ch. 6): time per control step (set update + parameters + solve),
compiled, over a long run in the fixed-complexity (template) form, against the text's growing form
(6.7) whose set update and QP grow with t. Goal (issue): <= 0.3 ms per step compiled, constant
over 1000 steps; Table 6.1 (Gurobi, i9): 2.6-3.8 ms per horizon."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from casadi_rmpc.codegen import compile_bank, compile_solver
from casadi_rmpc.plants import OffsetPlant
from casadi_rmpc.runtime import AdaptiveController, MPCController, simulate
from casadi_rmpc.scenarios import _ch6
from casadi_rmpc.timing import stats

TABLE_6_1_S = {"N_t=1": 0.0033, "N_t=2": 0.0026, "N_t=3": 0.0038}


def _bounded_rate(prob):
    """A drift that stays inside Ω forever: ±0.0395 per step, turning at |θ| = 0.45."""
    state = {"theta": prob["theta0"].copy(), "dir": -1.0}

    def rate(t):
        if np.any(np.abs(state["theta"]) > 0.45):
            state["dir"] = -np.sign(state["theta"][0])
        step = state["dir"] * np.abs(prob["rate"])
        state["theta"] = state["theta"] + step
        return step
    return rate


def _windows(values, size: int) -> list:
    return [float(np.median(values[i:i + size])) for i in range(0, len(values) - size + 1, size)]


def run(fast: bool = False) -> dict:
    steps = 200 if fast else 1000
    out = {"steps": steps, "goal_step_s": 3e-4, "text_table_6_1_s": TABLE_6_1_S}
    with tempfile.TemporaryDirectory() as tmp:
        prob, K, XN, _, _, d = _ch6.e14_setup()
        solver = compile_solver(d, Path(tmp) / "e14")
        s = prob["system"]
        plant = OffsetPlant(s, prob["W"], prob["E"], prob["theta0"], _bounded_rate(prob), seed=0)
        log = _ch6.TruthLog(plant, prob["N"])
        ctl = AdaptiveController(MPCController(solver), _ch6.offset_learner(prob), log)
        x0 = np.zeros(2)
        r = simulate(ctl, plant, x0, steps)
        split = {k: stats([st.detail[k] for st in r.steps]) for k in ("update_s", "parameters_s", "solve_s")}
        total = [float(v) for v in r.latency_s]
        win = _windows(total, 100)
        out["e14_template_compiled"] = {
            "step": stats(total), "split": split, "median_per_100_steps_s": win,
            "last_over_first_window": win[-1] / win[0] if win else None,
            "truth_inside": bool(all(log.inside)), "feasible_steps": r.feasible_steps, "rebuilds": ctl.rebuilds,
            "qp_size": d.size()}

        grow = _ch6.offset_learner(prob, "growing")
        upd, facets = [], []
        for x, u, xn in zip(r.x[:-1], r.u, r.x[1:]):
            upd.append(grow.update(x, u, xn).time_s)
            facets.append(grow.facets)
        out["e14_growing_set_update"] = {"median_per_100_steps_s": _windows(upd, 100), "facets_final": facets[-1],
                                         "last_over_first_window": _windows(upd, 100)[-1] / _windows(upd, 100)[0]}
        out["e14_template_set_update_over_growing_at_end"] = split["update_s"]["median_s"] / _windows(upd, 100)[-1]

        lprob, system, bank = _ch6.lpv_setup()
        lsolvers = list(compile_bank(bank.bank, Path(tmp) / "e16"))
        lr, lctl, par, learner = _ch6.lpv_run(lsolvers, lprob, system, "vertex", 0, 100 if fast else 300, np.array([-0.9, 0.9]))
        per = {f"N_t={h}": stats([st.solution.members[h - 1].solve_time_s for st in lr.steps]) for h in (1, 2, 3)}
        lstep = stats(lr.latency_s)
        out["e16_lpv_compiled"] = {
            "per_horizon_solve": per, "step": lstep,
            "split": {k: stats([st.detail[k] for st in lr.steps]) for k in ("update_s", "parameters_s", "solve_s")},
            "table_6_1_over_measured_per_horizon": {k: TABLE_6_1_S[k] / per[k]["median_s"] for k in per},
            "table_6_1_total_over_measured_step": sum(TABLE_6_1_S.values()) / lstep["median_s"]}
    return out
