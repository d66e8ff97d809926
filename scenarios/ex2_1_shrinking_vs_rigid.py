"""E01 — Example 2.1: ROAs of shrinking tube (2.20) and rigid tube (2.24) MPC on P-2.25 (Fig. 2.3)."""

from __future__ import annotations

from pathlib import Path

from . import _lti

SUMMARY = "Example 2.1: shrinking vs rigid tube ROA on a 50x50 grid (Fig. 2.3)"
METHODS = ["shrinking_tube", "rigid_tube"]


def run(fast: bool, seed: int, out: Path) -> dict:
    n = 20 if fast else 50
    prob, K, solvers, build_s = _lti.build(METHODS)
    r = _lti.roas(prob, solvers, n)
    mc = {m: _lti.monte_carlo(prob, solvers[m], r[m].hull, 3 if fast else 20, 15 if fast else 40, seed)
          for m in METHODS}
    st, rt = r["shrinking_tube"].hull, r["rigid_tube"].hull
    figs = [_lti.roa_figure(prob, r, out / "roa.png", "Example 2.1: approximate ROAs (Fig. 2.3)"),
            _lti.trajectory_figure(prob, solvers, rt.vertices[0], 40, seed, out / "trajectory.png")]
    mc_total = {k: sum(mc[m][k] for m in METHODS) for k in
                ("runs", "steps", "state_violations", "input_violations", "infeasible_steps")}
    return {
        "grid": {"n": n, "extent": "state constraint box X", "fast_mode_note": "20x20 grid" if fast else None},
        "roa_area": {m: r[m].area() for m in METHODS},
        "roa_contains": {"st_contains_rt": bool(rt.issubset(st, tol=1e-7))},
        "feasible_points": {m: r[m].n_feasible for m in METHODS},
        "mc": {**mc_total, "per_method": mc, "seed": seed},
        "claims": {"text": "the shrinking-tube ROA entirely contains the rigid-tube ROA (Fig. 2.3)",
                   "reproduced": bool(rt.issubset(st, tol=1e-7))},
        "qp_size": _lti.sizes(solvers),
        "build_time_s": build_s,
        "online_time_s": _lti.timings(solvers, r["rigid_tube"].points[r["rigid_tube"].feasible][:200]),
        "choices": {m: solvers[m].declaration.info for m in METHODS},
        "figures": figs,
    }
