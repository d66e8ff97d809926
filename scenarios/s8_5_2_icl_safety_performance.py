"""E21 — §8.5.2: the safety vs performance trade-off of Algorithm 6's final sets: the average
closed-loop cost E[V̂^j̄] / V* over the same 100 disturbance sequences (Table 8.1).

Text: 1.04 (hull, ε = 0), 0.97 (ε = 0.3), 0.93 (ε = 0.5): the cost falls as ε grows.
"""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _icl

SUMMARY = "§8.5.2: RMPC-ICL cost ratios E[V̂]/V* for ε = 0, 0.3, 0.5 (Table 8.1)"
EXTRAS = ("learning",)  # checked before the run starts (casadi_rmpc._optional.check_extras)
CLAIMS = (
    Claim("hull_costs_at_least_v_star", "the hull (a subset of the true constraints) never beats V*", "claims/hull_costs_at_least_v_star", kind="guarantee"),
    Claim("cost_ratio_eps_0.0", "Table 8.1: E[V̂]/V* ≈ 1.04 for ε = 0.0 (within 3%)", "cases/0/cost_ratio", "within", 1.04, tol=0.03),
    Claim("cost_ratio_eps_0.3", "Table 8.1: E[V̂]/V* ≈ 0.97 for ε = 0.3 (within 3%)", "cases/1/cost_ratio", "within", 0.97, tol=0.03),
    Claim("cost_ratio_eps_0.5", "Table 8.1: E[V̂]/V* ≈ 0.93 for ε = 0.5 (within 3%)", "cases/2/cost_ratio", "within", 0.93, tol=0.03),
)


def run(fast: bool, seed: int, out: Path) -> dict:
    r = _icl.campaign(fast, seed, out)
    by_eps = {c["epsilon"]: c["cost_ratio"] for c in r["cases"]}
    claims = {"hull_costs_at_least_v_star": by_eps[0.0] >= 1.0 - 1e-9,
              "cost_falls_with_epsilon_main_seed": by_eps[0.0] >= by_eps[0.3] >= by_eps[0.5]}
    return {**_icl.public(r), "claims": claims,
            "figures": [_icl.fig_costs(r, out / "cost_ratios.png"), _icl.fig_sets(r, out / "constraint_sets.png")]}
