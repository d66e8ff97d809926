"""E18 — §7.5.1: probability of Disturbance Support Failure, LRBF vs convex hull (Figs. 7.1-7.2)."""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _lrbf

SUMMARY = "LRBF (Algorithm 5): P(DSF) per iteration vs the convex-hull support (Figs. 7.1, 7.2)"
CLAIMS = (
    Claim("uniform_alpha_0.05_below_alpha", "Theorem 7.1: P(DSF) <= α at every iteration (uniform, α = 0.05)", "claims/uniform_alpha_0.05/p_dsf_below_alpha_every_iteration", kind="guarantee"),
    Claim("uniform_alpha_0.7_below_alpha", "Theorem 7.1: P(DSF) <= α at every iteration (uniform, α = 0.7)", "claims/uniform_alpha_0.7/p_dsf_below_alpha_every_iteration", kind="guarantee"),
    Claim("truncated_normal_alpha_0.05_below_alpha", "Theorem 7.1: P(DSF) <= α at every iteration (truncated_normal, α = 0.05)", "claims/truncated_normal_alpha_0.05/p_dsf_below_alpha_every_iteration", kind="guarantee"),
    Claim("truncated_normal_alpha_0.7_below_alpha", "Theorem 7.1: P(DSF) <= α at every iteration (truncated_normal, α = 0.7)", "claims/truncated_normal_alpha_0.7/p_dsf_below_alpha_every_iteration", kind="guarantee"),
    Claim("uniform_alpha_0.05_reduction", "Fig. 7.1-7.2: LRBF's P(DSF) is lower than the hull's by at least 94% (uniform, α = 0.05)", "claims/uniform_alpha_0.05/dsf_reduction_vs_hull_measured", "at_least", 0.94),
    Claim("uniform_alpha_0.7_reduction", "Fig. 7.1-7.2: LRBF's P(DSF) is lower than the hull's by at least 61% (uniform, α = 0.7)", "claims/uniform_alpha_0.7/dsf_reduction_vs_hull_measured", "at_least", 0.61),
    Claim("truncated_normal_alpha_0.05_reduction", "Fig. 7.1-7.2: LRBF's P(DSF) is lower than the hull's by at least 99% (truncated_normal, α = 0.05)", "claims/truncated_normal_alpha_0.05/dsf_reduction_vs_hull_measured", "at_least", 0.99),
    Claim("truncated_normal_alpha_0.7_reduction", "Fig. 7.1-7.2: LRBF's P(DSF) is lower than the hull's by at least 96% (truncated_normal, α = 0.7)", "claims/truncated_normal_alpha_0.7/dsf_reduction_vs_hull_measured", "at_least", 0.96),
)
TEXT = {("uniform", 0.05): 0.94, ("uniform", 0.70): 0.61,
        ("truncated_normal", 0.05): 0.99, ("truncated_normal", 0.70): 0.96}


def run(fast: bool, seed: int, out: Path, workers=None, scheduler=None) -> dict:
    r = _lrbf.campaign(fast, seed, workers, scheduler)
    claims = {}
    for c in r["cases"]:
        key = f"{c['family']}_alpha_{c['alpha']}"
        lr = [p for p in c["p_dsf_lrbf"][1:] if p is not None]
        claims[key] = {
            "dsf_reduction_vs_hull_measured": _lrbf.mean_reduction(c["p_dsf_lrbf"], c["p_dsf_hull"]),
            "dsf_reduction_vs_hull_text": TEXT[(c["family"], c["alpha"])],
            "max_p_dsf_lrbf_j_ge_2": max(lr) if lr else None,
            "p_dsf_below_alpha_every_iteration": all(p <= c["alpha"] for p in lr),
        }
    figs = [_lrbf.figure([c for c in r["cases"]], "p_dsf_lrbf", "p_dsf_hull", "P(DSF)",
                         "Probability of Disturbance Support Failure (Figs. 7.1-7.2)", out / "dsf.png",
                         symlog=True)]
    return {**r, "claims": claims, "figures": figs,
            "note": "the text's truncated-normal claim is 'at least 99%/96% lower until j = 3, then 0'; "
                    "the measured number here is the mean reduction over j >= 2 for every case"}


codegen_declarations = _lrbf.codegen_declarations
CODEGEN_BOX = _lrbf.CODEGEN_BOX
