"""E06 — §3.4.1: Chapter 3's adaptive-horizon robust MPC (N = 5) vs the tube MPC of [15, §5].

Fig. 3.1 (ROA overlay), Table 3.1 (online times per horizon). Text: ours ≈ 1.05x the tube MPC's
ROA, containing 98% of it, and the tube MPC slower at every N than all our N_t together (≈ 15x).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from casadi_rmpc.experiments.claims import Claim
from casadi_rmpc.experiments.seeds import stream

from . import _lpv

SUMMARY = "§3.4.1: Ch. 3 robust MPC vs the polytopic tube MPC of [15] on P-2.54 (Fig. 3.1, Table 3.1)"
CLAIMS = (
    Claim("tube15_grid_hull_inside_certified_outer", "the tube MPC's grid-hull ROA lies inside its certified outer bound",
          "tube15_certified/grid_hull_inside_outer", kind="guarantee"),
    Claim("roa_ratio_vs_tube15", "Fig. 3.1: the approximate ROA is about 1.05x the tube MPC's of [15] (within 10%)", "roa_ratio_vs_tube15", "within", 1.05, tol=0.1),
    Claim("roa_containment_vs_tube15", "Fig. 3.1: it contains 98% of the tube MPC's ROA (within 2 points)", "roa_containment_vs_tube15", "at_least", 0.98, tol=0.02),
    Claim("speedup_at_N5", "Table 3.1: the tube MPC at N = 5 is about 15x slower than all five horizons together (at least 15.3x less 10%)", "speedup_tube15_over_ours_up_to_N/N=5", "at_least", 15.3, tol=1.53),
    Claim("mc_no_violations", "closed loop under vertex switching and the true model: no violation, never infeasible", "claims/mc_no_violations", kind="guarantee"),
)
N = 5
TEXT_TABLE_3_1 = {"proposed": [0.0026, 0.0023, 0.0038, 0.0056, 0.0078],
                  "tube15": [0.0062, 0.0753, 0.1612, 0.2556, 0.3384]}


def run(fast: bool, seed: int, out: Path) -> dict:
    prob, bank, solvers, off_ch3 = _lpv.ch3(N)
    n_dirs = _lpv.n_directions(fast)
    polys = [_lpv.direction_hull(d, n_dirs) for d in bank.declarations]
    ours = _lpv.union_area(polys, prob.X)

    Z, z_info = _lpv.lpv_z(_lpv.KZ_E06)
    horizons = [1, 2] if fast else list(range(1, N + 1))
    grid_n = 6 if fast else 10
    tube = _lpv.tube15_roa(Z, bank.terminal_set, bank.P, horizons, grid_n)
    best_N = max(tube, key=lambda h: tube[h]["area"])
    tube_hull = tube[best_N]["hull"]
    tube_area = tube[best_N]["area"]
    ratio = ours / tube_area if tube_area > 0 else None
    share = _lpv.share_inside([tube_hull], polys, prob.X)
    cert = _lpv.tube15_certified(tube[best_N], n_dirs)  # the best horizon's ROA, certified both ways

    rng = stream(seed)
    xs = _lpv.starts_from(polys, 40 if fast else 200, scale=0.98)
    xs = np.vstack([xs, rng.uniform(-1, 1, (10, 2))])
    ours_t = _lpv.online_times(solvers, xs)
    ours_warm = _lpv.warm_online_times(bank.declarations, xs, out)
    tube_t = {f"N={h}": _lpv.summary(tube[h]["times"]) for h in tube}  # at feasible grid states
    tube_t_all = {f"N={h}": _lpv.summary(tube[h]["times_all"]) for h in tube}
    total_ours = sum(v["median_s"] for v in ours_t.values())
    speedup = {f"N={h}": tube_t[f"N={h}"]["median_s"] / sum(ours_t[f"N_t={k}"]["median_s"] for k in range(1, h + 1))
               for h in tube if tube_t[f"N={h}"]["median_s"] is not None}

    starts = _lpv.starts_from(polys, 6 if fast else 40)
    mc = _lpv.monte_carlo(_lpv.ch3_controller(solvers), starts, 10 if fast else 30, seed, prob.X, prob.U)

    figs = [_lpv.roa_figure([("Proposed robust MPC (Ch. 3), N = 5", polys),
                             (f"Tube MPC [15], N = {best_N}", [tube_hull]),
                             (f"Tube MPC [15], N = {best_N}: certified inner (support LPs)", [cert["inner"]])],
                            out / "roa.png",
                            "Fig. 3.1 (§3.4.1): approximate ROAs"),
            _lpv.time_table_figure({"proposed (per N_t)": {h: ours_t[f"N_t={h}"]["median_s"] for h in range(1, N + 1)},
                                    "tube [15] (LP)": {h: tube_t[f"N={h}"]["median_s"] for h in tube},
                                    "text: proposed": dict(zip(range(1, 6), TEXT_TABLE_3_1["proposed"])),
                                    "text: tube [15]": dict(zip(range(1, 6), TEXT_TABLE_3_1["tube15"]))},
                                   out / "online_times.png", "Table 3.1 (§3.4.1): online times")]
    return {
        "problem": prob.source, "N": N, "K": _lpv.K_CH3.tolist(), "fast": fast,
        "roa_volume": {"proposed_ch3": ours, "proposed_ch3_hull": _hull_area(polys),
                       "proposed_ch3_per_Nt": [0.0 if p is None else p.volume() for p in polys],
                       "tube15": tube_area, "tube15_per_N": {str(h): tube[h]["area"] for h in tube},
                       "terminal_set": bank.terminal_set.volume()},
        "tube15_best_horizon": best_N,
        "roa_ratio_vs_tube15": ratio, "roa_containment_vs_tube15": share,
        "tube15_certified": cert["record"],
        "roa_ratio_vs_tube15_certified": (ours / cert["record"]["inner_area"] if cert["record"]["inner_area"] else None,
                                          ours / cert["record"]["outer_area"] if cert["record"]["outer_area"] else None),
        "online_time_s": {"proposed_ch3": ours_t, "proposed_ch3_all_horizons_median_s": total_ours,
                          "proposed_ch3_warm_daqp": ours_warm,
                          "proposed_ch3_warm_daqp_all_horizons_median_s": sum(v["median_s"] for v in ours_warm.values()),
                          "tube15": tube_t, "tube15_all_grid_states": tube_t_all},
        "speedup_tube15_over_ours_up_to_N": speedup,
        "offline_time_s": {"terminal_set_and_declarations": off_ch3, "tube15_Z": z_info["time_s"]},
        "tube15": {"Z": z_info, "grid": grid_n, "horizons": horizons,
                   "qp_size": {str(h): tube[h]["size"] for h in tube}},
        "qp_size": {f"N_t={i + 1}": d.size() for i, d in enumerate(bank.declarations)},
        "mc": mc,
        "text": {"roa_ratio_vs_tube15": 1.05, "roa_containment_vs_tube15": 0.98, "speedup_at_N5": 15.3,
                 "table_3_1_s": TEXT_TABLE_3_1},
        "choices": {**_lpv.CHOICES, "directions_n": _lpv.n_directions(fast), "w_tilde_max": bank.w_tilde_max,
                    "fast_mode": "16 directions, tube grid 6x6 and N <= 2" if fast else None},
        "claims": {"mc_no_violations": _lpv.no_violations(mc)},
        "figures": figs,
    }


def _hull_area(polys) -> float:
    from casadi_rmpc.sets import convex_hull

    V = np.vstack([p.vertices for p in polys if p is not None])
    return convex_hull(V).volume()


def codegen_declarations() -> dict:
    prob, bank, _, _ = _lpv.ch3(N)
    return {f"ch3_N{i + 1}": d for i, d in enumerate(bank.declarations)}


def export_controllers() -> dict:
    """`casadi-rmpc export`: the whole bank, every horizon solved in C and the cheapest applied (3.9)."""
    return {"ch3_bank": _lpv.ch3(N)[1].bank}
