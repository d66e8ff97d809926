"""E19 — §7.5.2: normalized closed-loop cost E[V̂^j] / V* of LRBF (Figs. 7.3-7.4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.experiments.claims import Claim

from . import _lrbf

SUMMARY = "LRBF (Algorithm 5): normalized average closed-loop cost per iteration (Figs. 7.3, 7.4)"
CLAIMS = (
    Claim("uniform_alpha_0.05_after_j5", "Figs. 7.3-7.4: cost within 0.5% of V* after 5 iterations (uniform, α = 0.05)", "claims/uniform_alpha_0.05/max_abs_deviation_after_j5_measured", "at_most", 0.005),
    Claim("uniform_alpha_0.7_after_j5", "Figs. 7.3-7.4: cost within 0.5% of V* after 5 iterations (uniform, α = 0.7)", "claims/uniform_alpha_0.7/max_abs_deviation_after_j5_measured", "at_most", 0.005),
    Claim("truncated_normal_alpha_0.05_after_j5", "Figs. 7.3-7.4: cost within 3.0% of V* after 5 iterations (truncated_normal, α = 0.05)", "claims/truncated_normal_alpha_0.05/max_abs_deviation_after_j5_measured", "at_most", 0.03),
    Claim("truncated_normal_alpha_0.7_after_j5", "Figs. 7.3-7.4: cost within 3.0% of V* after 5 iterations (truncated_normal, α = 0.7)", "claims/truncated_normal_alpha_0.7/max_abs_deviation_after_j5_measured", "at_most", 0.03),
    Claim("uniform_alpha_0.05_until_j5", "Figs. 7.3-7.4: at most 13.0% above V* until j = 5 (uniform, α = 0.05)", "claims/uniform_alpha_0.05/max_excess_until_j5_measured", "at_most", 0.13),
    Claim("uniform_alpha_0.7_until_j5", "Figs. 7.3-7.4: at most 0.3% above V* until j = 5 (uniform, α = 0.7)", "claims/uniform_alpha_0.7/max_excess_until_j5_measured", "at_most", 0.003),
    Claim("truncated_normal_alpha_0.05_until_j5", "Figs. 7.3-7.4: at most 10.0% above V* until j = 5 (truncated_normal, α = 0.05)", "claims/truncated_normal_alpha_0.05/max_excess_until_j5_measured", "at_most", 0.1),
    Claim("truncated_normal_alpha_0.7_until_j5", "Figs. 7.3-7.4: at most 4.0% above V* until j = 5 (truncated_normal, α = 0.7)", "claims/truncated_normal_alpha_0.7/max_excess_until_j5_measured", "at_most", 0.04),
)
TEXT_WITHIN_AFTER_5 = {"uniform": 0.005, "truncated_normal": 0.03}
TEXT_MAX_UNTIL_5 = {("uniform", 0.05): 0.13, ("truncated_normal", 0.05): 0.10,
                    ("uniform", 0.70): 0.003, ("truncated_normal", 0.70): 0.04}


def run(fast: bool, seed: int, out: Path, workers=None, scheduler=None) -> dict:
    r = _lrbf.campaign(fast, seed, workers, scheduler)
    claims = {}
    for c in r["cases"]:
        ratios = c["cost_ratio"]
        after5 = [abs(x - 1) for x in ratios[5:] if x is not None]
        until5 = [x - 1 for x in ratios[:5] if x is not None]
        claims[f"{c['family']}_alpha_{c['alpha']}"] = {
            "max_abs_deviation_after_j5_measured": max(after5) if after5 else None,
            "within_after_j5_text": TEXT_WITHIN_AFTER_5[c["family"]],
            "max_excess_until_j5_measured": max(until5) if until5 else None,
            "max_excess_until_j5_text": TEXT_MAX_UNTIL_5[(c["family"], c["alpha"])],
            "mean_cost_ratio": float(np.mean([x for x in ratios if x is not None])) if any(ratios) else None,
        }
    figs = [_lrbf.figure(r["cases"], "cost_ratio", None, "E[V^j] / V*",
                         "Normalized average closed-loop cost (Figs. 7.3-7.4)", out / "cost.png",
                         labels=("LRBF", ""))]
    return {**r, "claims": claims, "figures": figs}


codegen_declarations = _lrbf.codegen_declarations
CODEGEN_BOX = _lrbf.CODEGEN_BOX
