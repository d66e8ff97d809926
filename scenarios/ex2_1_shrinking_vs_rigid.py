"""E01 — Example 2.1: ROAs of shrinking tube (2.20) and rigid tube (2.24) MPC on P-2.25 (Fig. 2.3)."""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _lti

SUMMARY = "Example 2.1: shrinking vs rigid tube ROA on a 50x50 grid (Fig. 2.3)"
CLAIMS = (
    Claim("grid_hulls_inside_certified_outer", "each grid-hull ROA lies inside its certified outer bound (support LPs)",
          "grid_hulls_inside_certified_outer", kind="guarantee"),
    Claim("st_contains_rt", "Fig. 2.3: the shrinking-tube ROA contains the rigid-tube ROA", "roa_contains/st_contains_rt"),
    Claim("no_state_violations", "closed loop: no state constraint violated (robust constraint satisfaction)", "mc/state_violations", "equals", 0, kind="guarantee"),
    Claim("no_input_violations", "closed loop: no input constraint violated", "mc/input_violations", "equals", 0, kind="guarantee"),
    Claim("recursively_feasible", "closed loop from inside the ROA: never infeasible (recursive feasibility)", "mc/infeasible_steps", "equals", 0, kind="guarantee"),
)
METHODS = ["shrinking_tube", "rigid_tube"]


def run(fast: bool, seed: int, out: Path) -> dict:
    res = _lti.compare(METHODS, fast, seed, out, "Example 2.1: approximate ROAs (Fig. 2.3)",
                       n_inside=3 if fast else 20, steps=15 if fast else 40)
    r = res.pop("roa")
    contains = bool(r["rigid_tube"].hull.issubset(r["shrinking_tube"].hull, tol=1e-7))
    return {**res, "roa_contains": {"st_contains_rt": contains},
            "claims": {"text": "the shrinking-tube ROA entirely contains the rigid-tube ROA (Fig. 2.3)",
                       "reproduced": contains and _lti.no_violations(res["mc"])}}


def codegen_declarations() -> dict:
    return _lti.codegen_declarations(METHODS)
