"""E20 — §8.5.1: Algorithm 6 (RMPC-ICL), the SVM estimates for ε = 0.3, 0.5 and the convex hull
for ε = 0; j̄ and the Iteration Failure probability ε̂ of each final set (Fig. 8.1, Table 8.1).

Text: j̄ = 4 / 5 / 3 and ε̂ ≈ 0 / 0.01 / 0.04 for ε = 0 / 0.3 / 0.5, from 100 offline iterations.
"""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _icl

SUMMARY = "§8.5.1: RMPC-ICL (Algorithm 6): j̄ and ε̂ for ε = 0 (hull), 0.3, 0.5 (SVM) (Fig. 8.1, Table 8.1)"
EXTRAS = ("learning",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("eps_hat_below_epsilon", "Theorem 8.1: the empirical failure rate ε̂ stays below ε", "claims/eps_hat_below_epsilon", kind="guarantee"),
    Claim("hull_never_fails", "Prop. 8.2: the convex-hull set never fails", "claims/hull_never_fails", kind="guarantee"),
    Claim("hull_inside_true_constraints", "Prop. 8.2: the hull set lies inside the true constraints", "claims/hull_inside_true_constraints", kind="guarantee"),
    Claim("svm_certified", "Prop. 8.1: every SVM set is certified", "claims/svm_certified", kind="guarantee"),
    Claim("j_bar_eps_0.0", "Table 8.1: j̄ = 4 for ε = 0.0", "cases/0/j_bar", "equals", 4),
    Claim("j_bar_eps_0.3", "Table 8.1: j̄ = 5 for ε = 0.3", "cases/1/j_bar", "equals", 5),
    Claim("j_bar_eps_0.5", "Table 8.1: j̄ = 3 for ε = 0.5", "cases/2/j_bar", "equals", 3),
)


def run(fast: bool, seed: int, out: Path) -> dict:
    r = _icl.campaign(fast, seed, out)
    cases = r["cases"]
    claims = {
        "eps_hat_below_epsilon": all(c["eps_hat"] <= max(c["epsilon"], 0.0) for c in cases),
        "hull_never_fails": next(c for c in cases if c["epsilon"] == 0)["eps_hat"] == 0.0,
        "hull_inside_true_constraints": next(c for c in cases if c["epsilon"] == 0)["set_inside_true_constraints"],
        "svm_certified": all(c["certificate"].get("certified", True) for c in cases if c["epsilon"] > 0),
    }
    return {**_icl.public(r), "claims": claims, "figures": [_icl.fig_sets(r, out / "constraint_sets.png")]}
