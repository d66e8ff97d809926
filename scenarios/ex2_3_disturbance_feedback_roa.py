"""E03 — Example 2.3: ROA of disturbance-feedback MPC (2.29) vs the tube MPCs on P-2.25 (Fig. 2.4)."""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _lti

SUMMARY = "Example 2.3: disturbance feedback vs shrinking and rigid tube ROAs (Fig. 2.4)"
CLAIMS = (
    Claim("grid_hulls_inside_certified_outer", "each grid-hull ROA lies inside its certified outer bound (support LPs)",
          "grid_hulls_inside_certified_outer", kind="guarantee"),
    Claim("df_contains_st", "Fig. 2.4: the disturbance-feedback ROA contains the shrinking-tube ROA", "roa_contains/df_contains_st"),
    Claim("st_contains_rt", "Fig. 2.4: the shrinking-tube ROA contains the rigid-tube ROA", "roa_contains/st_contains_rt"),
    Claim("df_strictly_largest", "Fig. 2.4: disturbance feedback attains a strictly larger ROA than the shrinking tube", "df_strictly_larger_than_st"),
    Claim("no_state_violations", "closed loop: no state constraint violated (robust constraint satisfaction)", "mc/state_violations", "equals", 0, kind="guarantee"),
    Claim("no_input_violations", "closed loop: no input constraint violated", "mc/input_violations", "equals", 0, kind="guarantee"),
    Claim("recursively_feasible", "closed loop from inside the ROA: never infeasible (recursive feasibility)", "mc/infeasible_steps", "equals", 0, kind="guarantee"),
)
METHODS = ["disturbance_feedback", "shrinking_tube", "rigid_tube"]


def run(fast: bool, seed: int, out: Path) -> dict:
    res = _lti.compare(METHODS, fast, seed, out, "Example 2.3: approximate ROAs (Fig. 2.4)",
                       n_inside=2 if fast else 15, steps=12 if fast else 40)
    r = res.pop("roa")
    df, st, rt = (r[m] for m in METHODS)
    contains = {"df_contains_st": bool(st.hull.issubset(df.hull, tol=1e-7)),
                "st_contains_rt": bool(rt.hull.issubset(st.hull, tol=1e-7))}
    return {
        "N": 5, **res,
        "roa_contains": contains,
        "roa_area_ratio_df_vs_st": df.area() / max(st.area(), 1e-12),
        "df_strictly_larger_than_st": bool(df.n_feasible > st.n_feasible),
        "note": ("Containment DF ⊇ ST ⊇ RT is reproduced. With the maximal RPI terminal set the shrinking "
                 "tube already reaches every grid state that any policy can keep in X (x1 + 0.05 x2 + 0.1 "
                 "<= 8 binds at the corners), so DF and ST can coincide on the grid; the text's Fig. 2.4 "
                 "shows DF strictly larger, with a terminal set the text does not specify."),
        "claims": {"text": "DF attains the largest ROA: DF ⊇ shrinking ⊇ rigid (Figs. 2.3-2.4), no violations",
                   "reproduced": all(contains.values()) and _lti.no_violations(res["mc"])},
        "choices": {"N": "5 (as Example 2.1; not restated in Example 2.3)", **res["choices"]},
    }


def codegen_declarations() -> dict:
    return _lti.codegen_declarations(METHODS)
