"""E03 — Example 2.3: ROA of disturbance-feedback MPC (2.29) vs the tube MPCs on P-2.25 (Fig. 2.4)."""

from __future__ import annotations

from pathlib import Path

from . import _lti

SUMMARY = "Example 2.3: disturbance feedback vs shrinking and rigid tube ROAs (Fig. 2.4)"
METHODS = ["disturbance_feedback", "shrinking_tube", "rigid_tube"]


def run(fast: bool, seed: int, out: Path) -> dict:
    n = 20 if fast else 50
    prob, K, solvers, build_s = _lti.build(METHODS)
    r = _lti.roas(prob, solvers, n)
    mc = {m: _lti.monte_carlo(prob, solvers[m], r[m].hull, 2 if fast else 15, 12 if fast else 40, seed)
          for m in METHODS}
    df, st, rt = (r[m].hull for m in METHODS)
    contains = {"df_contains_st": bool(st.issubset(df, tol=1e-7)), "st_contains_rt": bool(rt.issubset(st, tol=1e-7))}
    figs = [_lti.roa_figure(prob, r, out / "roa.png", "Example 2.3: approximate ROAs (Fig. 2.4)"),
            _lti.trajectory_figure(prob, solvers, df.vertices[0], 40, seed, out / "trajectory.png")]
    mc_total = {k: sum(mc[m][k] for m in METHODS) for k in
                ("runs", "steps", "state_violations", "input_violations", "infeasible_steps")}
    return {
        "N": 5,
        "grid": {"n": n, "extent": "state constraint box X", "fast_mode_note": "20x20 grid" if fast else None},
        "roa_area": {m: r[m].area() for m in METHODS},
        "roa_contains": contains,
        "feasible_points": {m: r[m].n_feasible for m in METHODS},
        "mc": {**mc_total, "per_method": mc, "seed": seed},
        "roa_area_ratio_df_vs_st": r["disturbance_feedback"].area() / max(r["shrinking_tube"].area(), 1e-12),
        "df_strictly_larger_than_st": bool(r["disturbance_feedback"].n_feasible > r["shrinking_tube"].n_feasible),
        "note": ("Containment DF ⊇ ST ⊇ RT is reproduced. With the maximal RPI terminal set the shrinking "
                 "tube already reaches every grid state that any policy can keep in X (x1 + 0.05 x2 + 0.1 "
                 "<= 8 binds at the corners), so DF and ST can coincide on the grid; the text's Fig. 2.4 "
                 "shows DF strictly larger, with a terminal set the text does not specify."),
        "claims": {"text": "DF attains the largest ROA: DF ⊇ shrinking ⊇ rigid (Figs. 2.3-2.4), no violations",
                   "reproduced": all(contains.values()) and mc_total["state_violations"] == 0
                   and mc_total["input_violations"] == 0 and mc_total["infeasible_steps"] == 0},
        "qp_size": _lti.sizes(solvers),
        "build_time_s": build_s,
        "online_time_s": _lti.timings(solvers, r["rigid_tube"].points[r["rigid_tube"].feasible][:200]),
        "choices": {"N": "5 (as Example 2.1; not restated in Example 2.3)",
                    **{m: solvers[m].declaration.info for m in METHODS}},
        "figures": figs,
    }
