"""E11 — §4.5.3: Algorithm 1 (N = 3) vs Chapter 3's robust MPC with N = 3 (Fig. 4.3).

Text: Algorithm 1's approximate ROA is about 4% larger. Which K the Ch. 3 MPC used here is not
stated. The headline ratio uses the Ch. 3 controller as designed in §3.4 (K = -[0.4866, 0.4374]
and its own terminal set); the ratio with Algorithm 1's K = -[0.452, 0.418] and the same X_N,
which isolates the tightening, is reported next to it.
"""

from __future__ import annotations

from pathlib import Path

from casadi_rmpc.experiments.claims import Claim

from . import _lpv

SUMMARY = "§4.5.3: Algorithm 1 vs the Ch. 3 robust MPC, both N = 3, on P-2.54 (Fig. 4.3)"
CLAIMS = (
    Claim("roa_ratio_alg1_vs_ch3", "Fig. 4.3: Algorithm 1's ROA is about 4% larger than Ch. 3's with N = 3 (1.04x, within 2%)", "roa_ratio_alg1_vs_ch3", "within", 1.04, tol=0.02),
    Claim("mc_no_violations", "closed loop: no violation, never infeasible", "claims/mc_no_violations", kind="guarantee"),
)
N = 3


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, alg, solvers, _ = _lpv.alg1(N)
    n_dirs = _lpv.n_directions(fast)
    hull = _lpv.direction_hull(alg.declarations[-1], n_dirs)
    _, bank, ch3_solvers, _ = _lpv.ch3(N)  # as in §3.4
    polys = [_lpv.direction_hull(d, n_dirs) for d in bank.declarations]
    ch3_area = _lpv.union_area(polys, prob.X)
    _, bank_same, _, _ = _lpv.ch3(N, K=_lpv.K_CH4, terminal_set=alg.terminal_set)
    polys_same = [_lpv.direction_hull(d, n_dirs) for d in bank_same.declarations]
    ch3_same = _lpv.union_area(polys_same, prob.X)
    ours = hull.volume()
    # same grid estimate for both, so that the ratio does not mix exact and gridded areas
    ours_grid = _lpv.union_area([hull], prob.X)
    starts = _lpv.starts_from([hull], 6 if fast else 30)
    steps = 10 if fast else 30
    mc = {"alg1": _lpv.monte_carlo(_lpv.alg1_controller(solvers), starts, steps, seed, prob.X, prob.U),
          "ch3": _lpv.monte_carlo(_lpv.ch3_controller(ch3_solvers), _lpv.starts_from(polys, 6 if fast else 30),
                                  steps, seed, prob.X, prob.U)}
    figs = [_lpv.roa_figure([("Algorithm 1, N = 3", [hull]), ("Robust MPC of Ch. 3, N = 3", polys)],
                            out / "roa.png", "Fig. 4.3 (§4.5.3): approximate ROAs")]
    return {
        "problem": prob.source, "N": N, "fast": fast,
        "roa_volume": {"alg1": ours, "alg1_grid_estimate": ours_grid, "ch3": ch3_area,
                       "ch3_per_Nt": [0.0 if p is None else p.volume() for p in polys],
                       "ch3_same_K_and_terminal_set": ch3_same, "terminal_set": alg.terminal_set.volume(),
                       "ch3_terminal_set": bank.terminal_set.volume()},
        "roa_ratio_alg1_vs_ch3": ours_grid / ch3_area if ch3_area else None,
        "roa_ratio_alg1_vs_ch3_same_K": ours_grid / ch3_same if ch3_same else None,
        "roa_containment_ch3_in_alg1": _lpv.share_inside(polys, [hull], prob.X),
        "mc": mc,
        "text": {"roa_ratio_alg1_vs_ch3": 1.04},
        "choices": {**_lpv.CHOICES, "directions_n": n_dirs, "ch3_K": _lpv.K_CH3.tolist(),
                    "ch3_terminal_set": "its own X_N (3.5) under K = -[0.4866, 0.4374]",
                    "fast_mode": "16 directions" if fast else None},
        "claims": {"mc_no_violations": all(_lpv.no_violations(m) for m in mc.values())},
        "figures": figs,
    }
